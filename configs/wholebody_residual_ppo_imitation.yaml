# Residual PPO on the whole-body task, started from a DAgger fit of an anticipating expert.
# The expert (wrapper_kwargs.expert) is the paper's controller with two changes: while the reference
# is a setpoint it aims at the reference 0.5 s ahead (anticipate: true, from reference_preview), and its
# position error is clamped at 1 m instead of 0.3 m. The imitation stage (baselines/imitation.py) fits
# the residual to it by DAgger (4 rounds of 96,000 env steps) and fits the critic to the returns.
# Scenario `randomized` (omni_gym/scenarios/randomized.yaml) draws every mismatch from a range down to
# the nominal value, so the fit sees the arm with and without payload; under `all` (a 0.3-1 kg payload
# in every episode) it had kept only a quarter to a third of the expert's gain without one.
# n_timesteps equals the imitation stage's 384,000 steps, so the run ends there: that is the shipped
# omni_gym/pretrained/wholebody_residual_ppo_imitation (786 s). PPO after the imitation stage made
# the policy worse in both runs tried, on the `all` fit (README, whole-body results): with these
# hyperparameters (n_timesteps 1.3M, 100k steps: +3 % on payload from −51 %), and with learning rate
# 3e-5 and std 0.03 from the imitation checkpoint (wholebody_residual_ppo_imitation_ft.yaml). Raise
# n_timesteps to let PPO go on anyway.
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 384000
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
scenario: randomized
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 expert: {anticipate: true, max_position_error: 1.0},
                 observation_keys: [q, reference_velocity, position_error_base, orientation_error_base,
                                    velocity_error_base, preview_position_error_base, preview_orientation_error_base]}
imitation: {iterations: 4, steps: 96000, epochs: 30, batch_size: 512, learning_rate: 0.001, value_warmup: true}
initial_std: 0.1
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
