# Residual SAC on the vehicle task: learns a correction to the paper's torque-mode PD (§6).
env_id: omni_gym/YoubotBaseTracking-v0
algo: sac
n_timesteps: 100000
policy: MlpPolicy
policy_kwargs: {net_arch: [64, 64]}
hyperparams:
  learning_rate: 0.0001
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 2
  gradient_steps: 1
  ent_coef: 0.001
n_envs: 1
normalize: true
env_kwargs:
  wheel_model: rollers
  episode_duration: 20.0
  position_weight: 100.0
  orientation_weight: 20.0
  effort_weight: 0.01
  tracking_reward_start: 2.0
scenario: all
residual: true
wrapper_kwargs: {alpha: 0.1, append_baseline_action: true, residual_penalty: 0.5}
initial_std: 0.05
seed: 0
eval_freq: 20000
eval_episodes: 1
checkpoint_freq: 20000
