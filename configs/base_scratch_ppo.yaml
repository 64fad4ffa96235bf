# PPO from scratch on the vehicle task, with the batched envs of the shipped residual
# (base_residual_ppo_errors.yaml, then _all.yaml), no baseline: the policy outputs the whole normalised
# action (alpha = 1) from the whole observation, trained on scenario `all`. The README's comparison uses
# its 2.5M-step checkpoint, the residual's budget (2.5M env steps).
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 4000000
policy: MlpPolicy
policy_kwargs: {net_arch: [64, 64]}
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
residual: false
wrapper_kwargs: {alpha: 1.0, append_baseline_action: false}
initial_std: 0.3
seed: 0
eval_freq: 250000
eval_episodes: 2
checkpoint_freq: 250000
