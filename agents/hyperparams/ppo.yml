# rl-zoo3 format: python -m rl_zoo3.train --gym-packages qtoc_envs --env ID --algo ppo -conf agents/hyperparams/ppo.yml
# and python -m agents.train ID --algo ppo read the same entry (agents/config.py).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    actuation: continuous
  n_steps: 256
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0

qtoc/PMSMTorque-v0:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_kwargs:
    actuation: continuous
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0

# Double integrator (5.1), continuous u: the agent decides every K = 10 samples (0.46 ms; x_0 moves
# at most û h K / τ_0 = 12.4 per decision, its soft limit is 9.58), so the 275 ms step is ~600
# decisions; γ = 0.998 (horizon 1/(1 − γ) = 500 decisions); episode_end "target". reward "time"
# (−1 per sample outside the band) gave no settling agent in 500k steps (0/3 validation cases);
# the dense "tracking" reward is used.
qtoc/DoubleIntegrator-v0:
  n_timesteps: 2500000
  policy: MlpPolicy
  n_envs: 32
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
    reward: tracking
    episode_end: target
    decision_interval: 10
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.998
  gae_lambda: 0.98
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# PMSM speed (ch 7) through the torque cascade (command "torque": the action is T_e*/T̂_e, tracked
# by CS-MPC at every sample): K = 10 samples per decision (0.46 ms), the 275 ms step is ~600
# decisions, γ = 0.998; episode_end "target" with the tracking reward.
qtoc/PMSMSpeed-v0:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 32
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
    command: torque
    reward: tracking
    episode_end: target
    decision_interval: 10
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.998
  gae_lambda: 0.98
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"

