# Stage 2 of the imitation recipe: PPO from the imitation stage's checkpoint of
# wholebody_residual_ppo_imitation.yaml as it was at commit 248ec5a, with scenario `all` (run with
# --out runs/wb_im; init_from below; the config now trains on `randomized`), with a smaller
# learning rate (3e-5) and exploration std (0.03) than stage 1's PPO, which undid the imitated
# anticipation within 100k steps (README, whole-body results). Everything else as stage 1; the
# imitation key is dropped (a run started from init_from skips it anyway). An experiment that made the
# policy worse too (payload −44 / −39 / −14 % at 100k / 200k / 300k PPO steps, from −51 %; selection
# seeds, README); not shipped.
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 1300000
policy: MlpPolicy
policy_kwargs: {net_arch: {pi: [128, 128], vf: [128, 128]}}
hyperparams: {n_steps: 512, batch_size: 512, n_epochs: 10, learning_rate: 0.00003, gamma: 0.98, gae_lambda: 0.95,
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
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 expert: {anticipate: true, max_position_error: 1.0},
                 observation_keys: [q, reference_velocity, position_error_base, orientation_error_base,
                                    velocity_error_base, preview_position_error_base, preview_orientation_error_base]}
init_from: runs/wb_im/checkpoints/rl_model_384000_steps.zip
initial_std: 0.03
fixed_std: true
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
