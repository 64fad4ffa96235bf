# RL Baselines3 Zoo hyperparameters: residual SAC on top of the paper's computed-torque baseline.
# Same settings as configs/base_residual_sac.yaml and configs/wholebody_residual_sac.yaml (training
# scenario "all" written out in env_kwargs, the whole body's payload overrides applied).
#
#   python -m rl_zoo3.train --algo sac --env omni_gym/YoubotBaseTracking-v0 --gym-packages omni_gym \
#       --conf-file configs/zoo/sac.yml
#
# Differences from baselines.train: the Zoo cannot zero the actor's output layer, so the first policy is
# a small random residual (bounded by alpha) rather than exactly the baseline; learning_starts: 0 keeps
# the Zoo from a phase of uniformly random residuals. --env-kwargs on the command line REPLACES the
# env_kwargs below (it is not merged).
omni_gym/YoubotBaseTracking-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-4
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 2
  gradient_steps: 1
  ent_coef: 0.001
  learning_starts: 0
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper:
    - omni_gym.wrappers.ResidualWrapper:
        alpha: 0.1
        append_baseline_action: true
        residual_penalty: 0.5
  env_kwargs:
    wheel_model: rollers
    episode_duration: 20.0
    position_weight: 100.0
    orientation_weight: 20.0
    effort_weight: 0.01
    tracking_reward_start: 2.0
    # scenario "all" (omni_gym/scenarios/all.yaml)
    payload_mass: [5.0, 15.0]
    payload_location: base
    payload_offset: [0.10, 0.05, 0.0]
    floor_friction: [0.5, 0.8]
    wheel_friction: [0.05, 0.15]
    wheel_viscous_friction: [0.0, 0.005]
    motor_strength: [0.8, 1.0]
    action_delay: [1, 2]
    encoder_counts: 400
    obs_noise_std: 0.002

omni_gym/YoubotWholeBodyTracking-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 2
  gradient_steps: 1
  ent_coef: 'auto_0.01'
  target_entropy: -16.0
  learning_starts: 0
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper:
    - omni_gym.wrappers.ResidualWrapper:
        alpha: 0.2
        append_baseline_action: true
  env_kwargs:
    wheel_model: rollers
    position_weight: 10.0
    orientation_weight: 2.0
    effort_weight: 0.01
    tracking_reward_start: 10.0
    # scenario "all" with its whole-body overrides (a 0.3-1.0 kg payload at the tool tip)
    payload_mass: [0.3, 1.0]
    payload_location: ee
    payload_offset: [0.0, 0.0, 0.0]
    floor_friction: [0.5, 0.8]
    wheel_friction: [0.05, 0.15]
    wheel_viscous_friction: [0.0, 0.005]
    motor_strength: [0.8, 1.0]
    action_delay: [1, 2]
    encoder_counts: 400
    obs_noise_std: 0.002
