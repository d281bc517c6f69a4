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
