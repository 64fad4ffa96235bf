# Residual PPO with a linear policy (the residual is a linear map of the normalised observation: in
# effect a correction of the PD gains and a bias), on 8 batched envs (omni_gym's native vector env).
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 1000000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.0003, gamma: 0.98, gae_lambda: 0.95,
              clip_range: 0.2, ent_coef: 0.0}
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
scenario: all
residual: true
wrapper_kwargs: {alpha: 0.2, append_baseline_action: true, residual_penalty: 0.1}
initial_std: 0.1
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
