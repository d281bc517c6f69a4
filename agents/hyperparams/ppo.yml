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

# Double integrator (5.1), continuous u: the agent decides every K = 5 samples (0.23 ms; x_0 moves
# at most û h K / τ_0 = 6.2 per decision, less than the 9.58 between its soft limit and its trip
# level), reward "time" (−1 per sample outside the band) with episode_end "target", limit_penalty 20
# (a sample 1 % over |x_0| ≤ 9.58 costs 0.2, more than the 0.01 samples it can save), and the
# potential-based shaping of agents.shaping.DITimeToGo: Φ = −t*/h, t* the analytic minimum time
# (benchmarks.bounds.di_time), γ_s = 1, so each step's shaped reward is minus the time it loses
# and γ = 0.99 suffices. Without it (ppo.yml's earlier entry: "tracking" or "time" with the |error|
# potential, K = 2, 5 or 10, γ up to 1) PPO drifted or chattered and did not settle in ≤ 2.5 M steps.
# 5 M steps (was 2 M: the validation ratio still fell at 2 M, 1.10–1.11 on the three seeds).
qtoc/DoubleIntegrator-v0:
  n_timesteps: 5000000
  policy: MlpPolicy
  n_envs: 32
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
    reward: time
    episode_end: target
    decision_interval: 5
    limit_penalty: 20
  vec_env_wrapper:
    - agents.shaping.DITimeToGo: {actuation: continuous, gamma: 1.0, weight: 1.0}
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

# PMSM speed (ch 7) through the torque cascade (command "torque": the action is T_e*/T̂_e, tracked
# by CS-MPC at every sample): K = 10 samples per decision (0.46 ms), the 275 ms step is ~600
# decisions, γ = 0.998; episode_end "target" with the tracking reward. 5 M steps (was 1 M: the
# validation settled share was still rising at 1 M).
qtoc/PMSMSpeed-v0:
  n_timesteps: 5000000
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


# PMSM position (ch 9) through the torque cascade (command "torque": the action is T_e*/T̂_e, tracked
# by CS-MPC at every sample): K = 10 (0.46 ms), the step (bound 73.65 ms) is ~160 decisions, γ = 0.995
# (horizon 200 decisions); episode_end "target" with the tracking reward. 5 M steps (was 1 M, 0.96–1.14
# CPU-min, only seed 0 settling on the thesis step: the validation settled share was still rising).
qtoc/PMSMPosition-v0:
  n_timesteps: 5000000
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
  gamma: 0.995
  gae_lambda: 0.98
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"

# IM rotor flux (ch 9) through the cascade (command "torque": a_0 = T_e*/T̂_e, a_1 sets |ψ_r|* =
# 0.6 + 0.55 a_1 Wb, tracked by the inner loop at every sample): K = 10 samples per decision (0.46
# ms), the thesis step is ~100 decisions. Reward "time" (−1 per sample outside the bands) with
# the env's tracking-potential shaping (γ_s = 0.99, weight 200: the T_e band is ±0.2 N m, 2 % of
# T̂_e, so the mean |error|/scale potential is the only gradient near it) and a small initial
# action noise (log σ = −2); with the tracking reward alone no validation case settled in 0.5 M
# steps (the command wanders ±0.05 about T_e*/T̂_e).
qtoc/IMFlux-v0:
  n_timesteps: 5000000
  policy: MlpPolicy
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
    command: torque
    reward: time
    episode_end: target
    decision_interval: 10
    shaping_gamma: 0.99
    shaping_weight: 200
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"

# Two-mass shaft torque (ch 10) through the cascade (command "torque": a_0 = T_e*/T̂_e, tracked by
# the CS-MPC torque loop on the motor): the thesis step settles in ~5 ms (108 samples); K = 5 (0.23
# ms per decision), reward "time" with the tracking-potential shaping as IMFlux, and the whole 20 ms
# episode (episode_end "time_limit"): with "target" the agent learned to reach the band and not to
# hold T_s while both masses accelerate, and its validation share fell from 4–5/5 to 0–1/5 within
# 0.5 M steps (K = 2 at learning rate 3e-4, K = 5 at 1e-4). γ = 0.98 (≈ 50 decisions).
qtoc/TwoMassTorsion-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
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

# Abstract two-mass system (10.12), continuous u (ẋ_0 = u/τ_0): the TwoMassTorsion entry's recipe on the
# abstract model (K = 5, reward "time" with the tracking potential, the whole episode, learning rate
# 1e-4, γ = 0.98) and limit_penalty 20 as the DI's: with the default 1 the agent rode x_0 past its soft
# limit x̂_0 (75 samples on the thesis step) and beat the band bound, which holds |x_0| ≤ x̂_0.
qtoc/AbstractTwoMass-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 16
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs:
    actuation: continuous
    reward: time
    episode_end: time_limit
    decision_interval: 5
    limit_penalty: 20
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

# Triple integrator (9.5), continuous u: the position step (band bound 73.65 ms) is ~160 decisions at
# K = 10; reward "time" with the tracking potential (γ_s = 0.995, weight 200), episode_end "target",
# limit_penalty 20 as the DI (the speed x_1 and torque x_0 have soft limits), γ = 0.995.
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
    actuation: continuous
    reward: time
    episode_end: target
    decision_interval: 10
    limit_penalty: 20
    shaping_gamma: 0.995
    shaping_weight: 200
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

# IM speed (ch 9) through the cascade (command "torque": a_0 = T_e*/T̂_e, a_1 the flux command, the
# inner torque + flux loop at every sample): K = 20 samples per decision (0.92 ms; the thesis step takes
# 386 ms, ~420 decisions), PMSMSpeed's tracking reward with episode_end "target", γ = 0.995, λ = 0.98,
# log_std_init −1 (σ ≈ 0.37: the initial exploration does not swing the flux command across its range),
# 5 M steps, validation every 250,000 steps (3 cases); 11.9–13.0 CPU-min a seed. The three seeds settle on
# 3, 3 and 2 of their 3 validation cases at their best evaluation (which swings between 0 and 3 from
# 1.5 M steps on). Tried before: K = 40, γ = 0.99, 0.5 M steps (no validation case, any seed); K = 20
# with this recipe for 2 M steps (1 of 3 at best); K = 20 with reward "time" and the tracking potential
# (γ_s = 0.995, weight 200; none of 3 up to 1.75 M steps); K = 10, "time", γ = 0.998, 1.5 M (none).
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
    actuation: continuous
    command: torque
    reward: tracking
    episode_end: target
    decision_interval: 20
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.98
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
