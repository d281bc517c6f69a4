# rl-zoo3 format (see ppo.yml).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 1
  env_kwargs:
    actuation: finite
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 1000
  exploration_fraction: 0.2
  gamma: 0.99
