env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 2000000
policy: MlpPolicy
policy_kwargs:
  net_arch:
    pi: []
    vf:
    - 64
    - 64
hyperparams:
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
n_envs: 8
vec_env: native
normalize: true
env_kwargs:
  wheel_model: rollers
  episode_duration: 20.0
  position_weight: 100.0
  orientation_weight: 20.0
  effort_weight: 0.01
  tracking_reward_start: 2.0
  reference: smooth
  include_base_frame_errors: true
scenario: all
residual: true
wrapper_kwargs:
  alpha: 1.0
  append_baseline_action: true
  residual_penalty: 0.01
  observation_keys:
  - pose_error_base
  - velocity_error_base
  authority:
    error_low: 0.1
    error_high: 0.3
    velocity_error_low: 0.14
    velocity_error_high: 0.24
    velocity_filter_time: 0.3
    slip_low: 0.5
    slip_high: 1.0
    rise_time: 0.05
    trip_factor: 0.5
    slip_trip: 1.0
initial_std: 0.1
fixed_std: true
seed: 1
eval_freq: 250000
eval_episodes: 2
checkpoint_freq: 250000
init_from: runs/refs_smooth/checkpoints/rl_model_1000000_steps.zip
imitation: null
run_id: eb534f963fe44b5ba2aa1bcc7a90eafc
