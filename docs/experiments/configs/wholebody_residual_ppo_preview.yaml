# Residual PPO on the whole-body task: wholebody_residual_ppo_mlp.yaml (a 64-64 MLP residual on the errors
# in the base frame, exploration std held at 0.1, one stage under `all`, 8 batched envs) plus the pose
# errors against the reference 1 s ahead (reference_preview: 1.0), also in the base frame. Without them no
# policy can see the reference's 1.87 m jump at t = 15 s coming, and closing that jump is most of the RMS
# error after 10 s.
# The whole-body residual shipped before wholebody_residual_ppo_imitation (in the git history) was this
# run's 1.2M-step checkpoint
# (1,126 s for 1.3M steps beside another run): held-out RMS position error against the baseline
# (--seed 100 --skip 10, 20 episodes) −15.8 / −8.8 / −14.5 / −14.5 / −8.2 % on nominal / payload /
# friction / delay_noise / all. It closes the jump faster; it does not move before it.
# Not reliable: with --seed 1 the same config is worse than the baseline at every checkpoint evaluated
# (+13 … +46 % on the selection seeds); with --seed 2 its best checkpoint (1.0M) is −10.2 / −8.8 / −13.2 %
# on nominal / payload / all, its final one −4.8 / −8.1 / +24.5 % (README, whole-body results).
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
  reference_preview: 1.0
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [position_error_base, orientation_error_base, velocity_error_base,
                                    preview_position_error_base, preview_orientation_error_base]}
initial_std: 0.1
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
