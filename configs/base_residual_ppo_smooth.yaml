# The shipped vehicle recipe, stage 1 of 2: residual PPO on the smooth random references (issue 17).
# Every episode follows a reference drawn from its seed, a Lissajous curve or minimum-jerk segments through
# random waypoints (reference: smooth; omni_gym.references), so the residual learns a correction of the
# paper's controller that holds on any smooth path, not the paper's lemniscate alone.
#
# A linear policy on the tracking errors in the base's heading frame (pose_error_base,
# velocity_error_base; include_base_frame_errors) and the baseline's action: in effect a correction of
# the paper's PD gains (K_P = 200, K_D = 150) plus a bias. The heading frame is what makes it hold on
# references that turn: on world-frame errors (base_residual_ppo_errors.yaml) the correction matches the
# wrench's body frame only at the paper's heading ψ = 0. alpha = 1 gives the residual the whole action
# range. Nominal first, where returns vary least between episodes; stage 2
# (base_residual_ppo_smooth_all.yaml) goes on under every mismatch at once. 8 batched envs.
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 1000000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [], vf: [64, 64]}}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.001, gamma: 0.98, gae_lambda: 0.95,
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
  reference: smooth
  include_base_frame_errors: true
scenario: nominal
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [pose_error_base, velocity_error_base]}
initial_std: 0.05
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
