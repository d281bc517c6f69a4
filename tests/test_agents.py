"""agents.train: an SB3 agent trains for a few hundred steps, saves, reloads and acts."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.train import hyperparameters, train  # noqa: E402


def test_train_ppo_saves_a_model_that_acts(tmp_path):
    from stable_baselines3 import PPO

    path = train("qtoc/PMSMTorque-v0", "ppo", timesteps=256, n_envs=2, out=tmp_path,
                 hp={"n_steps": 64, "batch_size": 64})
    model = PPO.load(path)
    env = gym.make("qtoc/PMSMTorque-v0", actuation="continuous")
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32).clip(-1, 1))


def test_hyperparameter_overrides_parse_json():
    hp = hyperparameters("ppo", ["n_steps=32", "gamma=0.9"])
    assert hp["n_steps"] == 32 and hp["gamma"] == 0.9
    with pytest.raises(ValueError, match="key=value"):
        hyperparameters("ppo", ["oops"])


def test_dqn_needs_finite_actuation(tmp_path):
    with pytest.raises(ValueError, match="actuation"):
        train("qtoc/PMSMTorque-v0", "dqn", timesteps=10, out=tmp_path, env_kwargs={"actuation": "continuous"})
