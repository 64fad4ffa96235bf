# Residual PPO on the vehicle task (on-policy; benefits from several envs).
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 200000
policy: MlpPolicy
policy_kwargs: {net_arch: [128, 128]}
hyperparams: {n_steps: 1024, batch_size: 256, n_epochs: 10, learning_rate: 0.0003, gamma: 0.98, gae_lambda: 0.95, clip_range: 0.2}
n_envs: 2
normalize: true
env_kwargs: {wheel_model: rollers, episode_duration: 20.0, position_weight: 100.0, orientation_weight: 20.0, tracking_reward_start: 2.0}
scenario: all
residual: true
wrapper_kwargs: {alpha: 0.2, append_baseline_action: true}
initial_std: 0.05
seed: 0
eval_freq: 20000
eval_episodes: 1
checkpoint_freq: 20000
