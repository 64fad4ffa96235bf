env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 384000
policy: MlpPolicy
policy_kwargs:
  net_arch:
    pi:
    - 128
    - 128
    vf:
    - 128
    - 128
hyperparams:
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  target_kl: 0.02
n_envs: 8
vec_env: native
normalize: true
env_kwargs:
  wheel_model: rollers
  position_weight: 10.0
  orientation_weight: 2.0
  effort_weight: 0.01
  tracking_reward_start: 10.0
  include_base_frame_errors: true
  reference_preview: 0.5
scenario: randomized
residual: true
wrapper_kwargs:
  alpha: 1.0
  append_baseline_action: true
  residual_penalty: 0.01
  expert:
    anticipate: true
    max_position_error: 1.0
  observation_keys:
  - q
  - reference_velocity
  - position_error_base
  - orientation_error_base
  - velocity_error_base
  - preview_position_error_base
  - preview_orientation_error_base
  authority:
    settle_error: 0.02
    settle_speed: 0.001
    slip_trip: 1.6
    engage_low: 0.3
    engage_high: 0.4
initial_std: 0.1
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
init_from: null
imitation:
  iterations: 4
  steps: 96000
  epochs: 30
  batch_size: 512
  learning_rate: 0.001
  value_warmup: true
