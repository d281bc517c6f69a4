"""Train a stable-baselines3 agent on a qtoc environment.

    python -m agents.train qtoc/PMSMTorque-v0 --algo ppo --timesteps 200000 --out runs/ppo_torque

The hyperparameters come from ``agents/hyperparams/<algo>.json`` (overridable with
``--hp key=value``). Discrete algorithms (DQN) need ``actuation="finite"``; SAC/TD3 need
``"continuous"``. The saved model (``<out>/model.zip``) can be benchmarked with
``python -m benchmarks.run --policy <algo>:<out>/model.zip``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym

import qtoc_envs  # noqa: F401  (registers the ids)

ALGOS = ("ppo", "a2c", "dqn", "sac", "td3")
HP_DIR = Path(__file__).with_name("hyperparams")


def algo_class(name: str):
    """The SB3 class for ``name`` (one of :data:`ALGOS`)."""
    import stable_baselines3 as sb3

    if name not in ALGOS:
        raise ValueError(f"algo: expected one of {ALGOS}, got {name!r}")
    return getattr(sb3, name.upper())


def hyperparameters(algo: str, overrides: list[str] | None = None) -> dict[str, Any]:
    """Defaults from ``hyperparams/<algo>.json`` with ``key=value`` overrides (JSON values)."""
    path = HP_DIR / f"{algo}.json"
    hp = json.loads(path.read_text()) if path.exists() else {}
    for item in overrides or []:
        if "=" not in item:
            raise ValueError(f"--hp: expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        try:
            hp[key] = json.loads(value)
        except json.JSONDecodeError:
            hp[key] = value
    return hp


def default_actuation(algo: str) -> str:
    return "finite" if algo == "dqn" else "continuous"


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict):
    """An SB3 VecEnv: the native batched env through ``qtoc_envs.sb3`` when available."""
    try:
        from qtoc_envs.sb3 import SB3VecEnv
    except ImportError:
        from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

        return sb3_make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    return SB3VecEnv(gym.make_vec(env_id, num_envs=n_envs, **env_kwargs), seed=seed)


def train(env_id: str, algo: str = "ppo", timesteps: int = 100_000, n_envs: int = 8, seed: int = 0,
          out: str | Path = "runs/model", env_kwargs: dict | None = None,
          hp: dict | None = None) -> Path:
    """Train and save; returns the path of the saved ``model.zip``."""
    env_kwargs = dict(env_kwargs or {})
    env_kwargs.setdefault("actuation", default_actuation(algo))
    cls = algo_class(algo)
    if algo in ("dqn",) and env_kwargs["actuation"] != "finite":
        raise ValueError("actuation: DQN needs 'finite'")
    if algo in ("sac", "td3") and env_kwargs["actuation"] != "continuous":
        raise ValueError(f"actuation: {algo.upper()} needs 'continuous'")
    venv = make_vec_env(env_id, 1 if algo in ("dqn", "sac", "td3") else n_envs, seed, env_kwargs)
    model = cls("MlpPolicy", venv, seed=seed, verbose=0, **(hp or {}))
    model.learn(total_timesteps=int(timesteps))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model")
    (out / "config.json").write_text(json.dumps({"env_id": env_id, "algo": algo, "env_kwargs": env_kwargs,
                                                 "timesteps": timesteps, "seed": seed, "hp": hp or {}},
                                                indent=2))
    return out / "model.zip"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("--algo", default="ppo", choices=ALGOS)
    ap.add_argument("--timesteps", type=int, default=100_000)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--actuation", choices=("finite", "continuous"))
    ap.add_argument("--reward", choices=("tracking", "time"), default="tracking")
    ap.add_argument("--out", default=None)
    ap.add_argument("--hp", nargs="*", default=[], help="hyperparameter overrides key=value")
    args = ap.parse_args(argv)
    env_kwargs = {"reward": args.reward}
    if args.actuation:
        env_kwargs["actuation"] = args.actuation
    out = args.out or f"runs/{args.algo}_{args.env_id.split('/')[-1]}"
    path = train(args.env_id, args.algo, args.timesteps, args.n_envs, args.seed, out, env_kwargs,
                 hyperparameters(args.algo, args.hp))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
