# Residual PPO on the whole-body task, stage 2 of 2: resumes stage 1 (wholebody_residual_ppo_errors.yaml,
# on the nominal robot) from its 700k-step checkpoint, the best of stage 1 on the selection seeds, under
# scenario `all` (payload, friction, weak motors, delay, encoders and noise at once) up to 1.3M env steps
# in all. Run with --resume in a folder holding that checkpoint (see omni_gym/pretrained/README.md).
env_id: omni_gym/YoubotWholeBodyTracking-v0
algo: ppo
n_timesteps: 1300000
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
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [position_error, orientation_error, velocity_error]}
initial_std: 0.05
seed: 0
eval_freq: 100000
eval_episodes: 2
checkpoint_freq: 100000
