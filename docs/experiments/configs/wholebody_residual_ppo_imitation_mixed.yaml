# The whole-body imitation recipe (wholebody_residual_ppo_imitation.yaml) on a training distribution of
# references instead of the paper's alone: each episode the paper's reference (half the episodes), a
# sequence of reachable end-effector setpoints, or a smooth path between such poses (reference:
# paper_mixed; omni_gym.references). The residual imitated on the paper's reference alone is worse
# than the baseline on other references, by up to 15× (docs/references.md); on the references where the
# anticipating expert does what the baseline does, the residual to fit is zero. Six rounds of
# 96,000 env steps (the paper's recipe has four), so that the paper's episodes are about as many as there.
# The learner sees the arm's joints (q[3:]) but not the base's world pose: the paper's path lies at
# x 2-6 m, y 3-5 m and the random families within 2 m of the origin, and what the residual should do
# does not depend on where the robot is (its errors are given in the base's heading frame).
# Tried, not shipped (docs/references.md, "The whole-body residual on other references"): behind the
# shipped authority it is 31-41 % below the baseline on `setpoints` in every scenario, but worse than the
# shipped network on the paper's reference under friction and delay, and on `paths` with a payload.
# python -m baselines.train --config docs/experiments/configs/wholebody_residual_ppo_imitation_mixed.yaml \
#     --out runs/wb_im_mixed   (467 s)
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 576000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [128, 128], vf: [128, 128]}}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.0001, gamma: 0.98, gae_lambda: 0.95,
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
  reference_preview: 0.5
  reference: paper_mixed
scenario: randomized
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 expert: {anticipate: true, max_position_error: 1.0},
                 observation_keys: ["q[3:]", reference_velocity, position_error_base, orientation_error_base,
                                    velocity_error_base, preview_position_error_base, preview_orientation_error_base]}
imitation: {iterations: 6, steps: 96000, epochs: 30, batch_size: 512, learning_rate: 0.001, value_warmup: true}
initial_std: 0.1
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
