# The whole-body residual shipped before 0.2's wholebody_residual_ppo_preview (in the git history).
# Residual PPO on the whole-body task, stage 1 of 2: the vehicle's recipe (base_residual_ppo_errors.yaml)
# on the end effector. A linear policy on position_error, orientation_error, velocity_error and the
# baseline's action (observation_keys, append_baseline_action), alpha = 1: in effect a learned
# correction of the task-space PD law of §4-5, including how hard it pushes beyond its error clamp
# (max_position_error = 0.3 m). Nominal first; stage 2 (wholebody_residual_ppo_errors_all.yaml) goes on
# under every mismatch at once. 8 batched envs (vec_env: native). A lower learning rate than the vehicle's
# (2e-4, not 1e-3) and target_kl: at 1e-3 the updates overshot (approx_kl up to 0.66) and returns fell.
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 1000000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.0002, gamma: 0.98, gae_lambda: 0.95,
              clip_range: 0.2, ent_coef: 0.0, target_kl: 0.02}
n_envs: 8
vec_env: native
normalize: true
env_kwargs:
  wheel_model: rollers
  position_weight: 10.0
  orientation_weight: 2.0
  effort_weight: 0.01
  tracking_reward_start: 10.0
scenario: nominal
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [position_error, orientation_error, velocity_error]}
initial_std: 0.05
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
