# The shipped vehicle recipe, stage 2 of 2: from stage 1's 1M-step model (base_residual_ppo_smooth.yaml,
# in runs/smooth_nominal) under every mismatch at once (scenario `all`) on the smooth random references,
# to 2M env steps in all, the exploration std held at 0.1 (fixed_std), as base_residual_ppo_errors_all.yaml.
# The shipped policy (base_residual_ppo_smooth_safe) is this run's 2.0M-step checkpoint, picked on the
# selection seeds and put behind the residual authority (omni_gym/pretrained/README.md).
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 2000000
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
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [pose_error_base, velocity_error_base]}
initial_std: 0.1
fixed_std: true
init_from: runs/smooth_nominal/checkpoints/rl_model_1000000_steps.zip
seed: 1
eval_freq: 250000
eval_episodes: 2
checkpoint_freq: 250000
