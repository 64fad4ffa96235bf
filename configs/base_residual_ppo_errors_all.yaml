# Residual PPO on the vehicle task, stage 2 of 2: from stage 1's 1M-step model
# (base_residual_ppo_errors.yaml, 1M steps on the nominal robot, in runs/err_nominal) under every mismatch
# at once (scenario `all`: payload, friction, weak motors, delay, encoders and noise) to 2.5M env steps in
# all, the budget of the from-scratch comparison (base_scratch_ppo.yaml). The exploration std is held at
# initial_std = 0.1 (fixed_std): learned, it shrank to 0.01-0.02 in the policy shipped before (which
# resumed stage 1 with --resume and a learned std), where PPO's clipped updates barely move the mean.
# The shipped policy is this run's 2.0M-step checkpoint, picked on the selection seeds
# (omni_gym/pretrained/README.md).
env_id: omni_gym/YoubotBaseTracking-v0
algo: ppo
n_timesteps: 2500000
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
scenario: all
residual: true
wrapper_kwargs: {alpha: 1.0, append_baseline_action: true, residual_penalty: 0.01,
                 observation_keys: [pose_error, velocity_error]}
initial_std: 0.1
fixed_std: true
init_from: runs/err_nominal/checkpoints/rl_model_1000000_steps.zip
seed: 1
eval_freq: 250000
eval_episodes: 2
checkpoint_freq: 250000
