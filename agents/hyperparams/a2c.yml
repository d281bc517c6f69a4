# rl-zoo3 format (see ppo.yml).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    actuation: continuous
  n_steps: 16
  learning_rate: 0.0007
  gamma: 0.99
