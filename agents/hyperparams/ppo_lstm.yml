# rl-zoo3 format (see ppo.yml).
default:
  n_timesteps: 100000
  policy: MlpLstmPolicy
  n_envs: 8
  env_kwargs:
    actuation: continuous
