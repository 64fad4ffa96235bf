# Tried (issue 17, item 4, whole body), not shipped: the vehicle's smooth-reference recipe on the whole body.
# A linear PPO residual on the end-effector errors in the base's heading frame and the baseline's action,
# trained on the paths family (smooth minimum-jerk paths between reachable poses) under scenario randomized,
# 1M env steps (998 s, --threads 1 --physics-threads 1). On the selection seeds (baselines.evaluate
# --reference paths --scenarios nominal payload friction delay_noise all --episodes 3 --seed 500000 --skip 4)
# the 0.5M checkpoint was worse than the baseline in four of five scenarios (−6.5 % under delay_noise only),
# the 1M one in all five (docs/experiments.md).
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
  episode_duration: 20.0
  position_weight: 10.0
  orientation_weight: 2.0
  effort_weight: 0.01
  tracking_reward_start: 4.0
  reference: paths
  include_base_frame_errors: true
scenario: randomized
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [position_error_base, orientation_error_base, velocity_error_base]}
initial_std: 0.05
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
