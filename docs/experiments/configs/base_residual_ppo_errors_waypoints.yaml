# The recipe on random references with the waypoints family alone (no setpoint episodes, whose 0.5 m
# jumps dominate the mixed family's return). Otherwise as base_residual_ppo_errors_refs.yaml below.
# Residual PPO on references other than the paper's (issue 17): the shipped vehicle recipe's stage 1
# (base_residual_ppo_errors.yaml) with every episode on a random reference family ("mixed": lissajous,
# waypoints or setpoints, drawn from the episode's seed). The shipped residual, trained on the paper's
# path, is 7-60x worse than the baseline on references whose heading turns (docs/references.md): its
# linear correction acts on world-frame errors, which match the body frame only at the paper's ψ = 0.
# Here the learner sees the errors in the base's heading frame (include_base_frame_errors).
#
# The stage-1 recipe: a linear policy on the tracking errors alone, on the nominal robot.
# The learner sees pose_error_base, velocity_error_base and the baseline's action (observation_keys), so its
# residual is a linear function of them: in effect a correction of the paper's PD gains (K_P = 200,
# K_D = 150) plus a bias. alpha = 1 gives the residual the whole action range (with alpha = 0.2 it
# cannot undo the baseline's chattering under delay). Nominal first, because there returns vary least
# between episodes; stage 2 (base_residual_ppo_errors_all.yaml) goes on under every mismatch at once.
# 8 batched envs (vec_env: native).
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
  reference: waypoints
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
