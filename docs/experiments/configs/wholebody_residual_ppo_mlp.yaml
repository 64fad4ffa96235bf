# Residual PPO on the whole-body task with a nonlinear residual on base-frame errors, in one stage under
# scenario `all`. The linear residual of wholebody_residual_ppo_errors*.yaml cannot represent what the
# baseline lacks: after the reference jumps (t = 15 s) its error clamp (max_position_error = 0.3 m) caps
# the approach speed, and pushing beyond the clamp is a dead-zone-like function of the error, acting
# through the base wrench in the base frame while the base turns through several radians. So: the env
# appends the errors in the base frame (include_base_frame_errors), the residual sees those and the
# baseline's action through a 64-64 MLP (its last layer starts at zero), and the exploration std is held
# at 0.1 (fixed_std), the recipe that worked for the vehicle. 8 batched envs (vec_env: native).
# Measured, NOT shipped: it did not learn (841 s for 1.3M steps; selection seeds --seed 500000, 4 episodes,
# --skip 10): +1.4 / −5.6 / +14.1 % RMS position error against the baseline on nominal / payload / all at
# 300k steps, +8.9 / +8.1 / +41.8 % at 1.3M. The same with tracking_reward_start: 0.0 (a reward on the
# whole approach too): +5.9 / +17.4 / +6.4 % at 300k, +27.8 / +15.2 / +52.5 % at 1.3M. With gSDE
# (use_sde: true, sde_sample_freq: -1, initial_std: 0.02): −8.2 / −0.5 / −11.3 % at 1.0M, +3.6 / +5.1 /
# +29.4 % at 1.3M. The README's
# whole-body results section has the rest.
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 1300000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}}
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
  include_base_frame_errors: true
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [position_error_base, orientation_error_base, velocity_error_base]}
initial_std: 0.1
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
