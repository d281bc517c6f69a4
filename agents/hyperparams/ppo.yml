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
