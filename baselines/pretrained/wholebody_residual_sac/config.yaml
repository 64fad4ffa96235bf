env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: sac
n_timesteps: 100000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 64
  - 64
hyperparams:
  learning_rate: 0.0003
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto_0.01
  target_entropy: -16.0
n_envs: 1
normalize: true
env_kwargs:
  wheel_model: rollers
  position_weight: 10.0
  orientation_weight: 2.0
  effort_weight: 0.01
  tracking_reward_start: 10.0
scenario: all
residual: true
wrapper_kwargs:
  alpha: 0.2
  append_baseline_action: true
initial_std: 0.05
seed: 0
eval_freq: 20000
eval_episodes: 1
checkpoint_freq: 20000
