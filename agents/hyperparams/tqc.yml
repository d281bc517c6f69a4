# rl-zoo3 format (see ppo.yml).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 1
  env_kwargs:
    actuation: continuous
  learning_starts: 1000
  gamma: 0.99
