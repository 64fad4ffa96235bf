# PPO from scratch on the whole-body task: the same budget (1.3M env steps), batched envs, reward,
# rollout and batch sizes as the PPO residuals (wholebody_residual_ppo_preview.yaml, shipped before the imitation one, and
# wholebody_residual_ppo_errors.yaml, then _all.yaml, the one shipped before; learning rate 3e-4 here),
# no baseline: an MLP policy outputs the whole normalised action (alpha = 1) from the whole observation,
# trained on scenario `all`. The vehicle's scratch run (base_scratch_ppo.yaml) has the same shape.
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 1300000
policy: MlpPolicy
policy_kwargs: {net_arch: [64, 64]}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.0003, gamma: 0.98, gae_lambda: 0.95,
              clip_range: 0.2, ent_coef: 0.0}
n_envs: 8
vec_env: native
normalize: true
env_kwargs:
  wheel_model: rollers
  position_weight: 10.0
  orientation_weight: 2.0
  effort_weight: 0.01
  tracking_reward_start: 10.0
scenario: all
residual: false
wrapper_kwargs: {alpha: 1.0, append_baseline_action: false}
initial_std: 0.3
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
