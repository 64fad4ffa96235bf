# RL Baselines3 Zoo hyperparameters: residual PPO on top of the paper's computed-torque baseline.
# The vehicle: the settings of configs/base_residual_ppo.yaml (training scenario "all" written out in
# env_kwargs; log_std_init = ln 0.1, baselines.train's initial_std). SB3's PPO initialises its action
# layer with gain 0.01, so the first policy is close to the baseline, as with baselines.train.
# The whole body: NOT TUNED; the shipped whole-body recipe needs baselines.train's imitation stage,
# which the Zoo does not have. These are the vehicle's PPO settings
# with the whole body's env and wrapper settings from configs/wholebody_residual_sac.yaml.
#
#   python -m rl_zoo3.train --algo ppo --env omni_gym/YoubotBaseTracking-v0 --gym-packages omni_gym \
#       --conf-file configs/zoo/ppo.yml
#
# --env-kwargs on the command line REPLACES the env_kwargs below (it is not merged).
omni_gym/YoubotBaseTracking-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 2
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.3026)"
  env_wrapper:
    - omni_gym.wrappers.ResidualWrapper:
        alpha: 0.2
        append_baseline_action: true
        residual_penalty: 0.1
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
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 2
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.3026)"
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
