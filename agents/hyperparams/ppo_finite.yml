# PPO on the finite-set actuation of envs whose ppo.yml entry is the continuous one (rl-zoo3 format,
# keyed by env id; one file per variant, since an entry is per env id):
#   python -m agents.train ID --algo ppo --conf agents/hyperparams/ppo_finite.yml
#   python -m rl_zoo3.train --gym-packages qtoc_envs --env ID --algo ppo -conf agents/hyperparams/ppo_finite.yml
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    actuation: finite
  n_steps: 256
  batch_size: 256

# Double integrator (5.1), finite u ∈ {−û, 0, +û} (Discrete(3)): ppo.yml's continuous entry with the
# finite actuation: K = 5 samples per decision (x_0 moves 4.6 per decision at h = 30.7 µs), reward
# "time", episode_end "target", limit_penalty 20 and the time-to-go shaping of agents.shaping.DITimeToGo.
qtoc/DoubleIntegrator-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 32
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: finite
    reward: time
    episode_end: target
    decision_interval: 5
    limit_penalty: 20
  vec_env_wrapper:
    - agents.shaping.DITimeToGo: {actuation: finite, gamma: 1.0, weight: 1.0}
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# Two-mass shaft torque (ch 10), finite actuation through the cascade (command "torque": a_0 =
# T_e*/T̂_e in a Box, tracked by the FS-MPC torque loop on the motor among the eight switching
# states): ppo.yml's continuous entry with the finite inner loop.
qtoc/TwoMassTorsion-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: finite
    command: torque
    reward: time
    episode_end: time_limit
    decision_interval: 5
    shaping_gamma: 0.99
    shaping_weight: 200
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0001
  gamma: 0.98
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"

# Abstract two-mass system (10.12), finite u ∈ {−1, 0, +1} (Discrete(3)): ppo.yml's continuous entry
# (K = 5, reward "time" with the tracking potential, the whole episode, limit_penalty 20).
qtoc/AbstractTwoMass-v0:
  n_timesteps: 2000000
  n_envs: 16
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    reward: time
    episode_end: time_limit
    decision_interval: 5
    limit_penalty: 20
    shaping_gamma: 0.99
    shaping_weight: 200
  learning_rate: 0.0001
  gamma: 0.98
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=[64, 64])"

# Triple integrator (9.5), finite u ∈ {−1, 0, +1}: ppo.yml's continuous entry with the finite actuation.
qtoc/TripleIntegrator-v0:
  n_timesteps: 2000000
  n_envs: 32
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    reward: time
    episode_end: target
    decision_interval: 10
    limit_penalty: 20
    shaping_gamma: 0.995
    shaping_weight: 200
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64])"

# PMSM speed (ch 7), finite actuation through the cascade (command "torque": T_e*/T̂_e tracked by the
# FS-MPC torque loop + MTPA among the switching states): ppo.yml's continuous entry.
qtoc/PMSMSpeed-v0:
  n_timesteps: 1000000
  n_envs: 32
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    command: torque
    reward: tracking
    episode_end: target
    decision_interval: 10
  learning_rate: 0.0003
  gamma: 0.998
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64])"

# PMSM position (ch 9), finite actuation through the cascade (the FS-MPC torque loop): ppo.yml's
# continuous entry.
qtoc/PMSMPosition-v0:
  n_timesteps: 1000000
  n_envs: 32
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    command: torque
    reward: tracking
    episode_end: target
    decision_interval: 10
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64])"

# IM rotor flux (ch 9), finite actuation through the cascade (the FS-MPC torque + flux loop (6.16)–(6.22)):
# ppo.yml's continuous entry, 2 M steps (the continuous seeds first settled validation cases at 0.9 M).
qtoc/IMFlux-v0:
  n_timesteps: 2000000
  n_envs: 16
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    command: torque
    reward: time
    episode_end: target
    decision_interval: 10
    shaping_gamma: 0.99
    shaping_weight: 200
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"

# IM speed (ch 9), finite actuation through the cascade: ppo.yml's continuous entry (K = 20, γ = 0.995,
# λ = 0.98, log_std_init −1, 5 M steps, validation every 250,000 steps). Before it, the K = 40, 0.5 M-step
# entry settled no validation case on any seed.
qtoc/IMSpeed-v0:
  n_timesteps: 5000000
  n_envs: 16
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
    command: torque
    reward: tracking
    episode_end: target
    decision_interval: 20
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

# PMSM torque (ch 3–4), finite actuation: the switching state itself (Discrete(8)), ppo.yml's entry
# (the 98-sample episode, tracking reward).
qtoc/PMSMTorque-v0:
  n_timesteps: 1000000
  n_envs: 16
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  ent_coef: 0.0
  env_kwargs:
    actuation: finite
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=[64, 64])"
