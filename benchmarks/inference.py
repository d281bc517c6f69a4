"""Decision time of a learned policy: SB3 ``predict`` against its export (``agents.export``).

    python -m benchmarks.inference [--decisions 3000] [--env PMSMTorque]

For each algorithm with SB3's default ``MlpPolicy`` (PPO/A2C: 64-64 tanh; SAC/TD3:
256-256 ReLU; DQN: 64-64 ReLU) on the env's observation and action spaces, under a
``VecNormalize`` with non-trivial statistics, the same decisions on the thesis step are
timed twice on one core (``benchmarks.throughput``'s timing loop, the env stepped between
decisions): ``VecNormalize.normalize_obs`` + ``model.predict(deterministic=True)``, and
the exported forward pass ``ExportedPolicy.predict`` (same actions to 1e-6, tested in
tests/test_export.py). Prints median and p99 [µs] and RTF = h / median for both. The
weights are SB3's initial ones: the cost of a forward pass does not depend on their values.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from .throughput import MAX_COUNT, _time_policy

ALGOS = (("PPO", "continuous"), ("A2C", "continuous"), ("SAC", "continuous"), ("TD3", "continuous"),
         ("PPO", "finite"), ("DQN", "finite"))


class _SB3Normalized:
    """What the benchmark runs for an SB3 model: normalise with frozen statistics, then predict."""

    def __init__(self, model, vec_normalize) -> None:
        self.model, self.vn = model, vec_normalize

    def predict(self, obs, deterministic: bool = True):
        return self.model.predict(self.vn.normalize_obs(obs), deterministic=deterministic)

    def reset(self) -> None:
        pass


def _models(env_id: str, algo: str, actuation: str):
    import gymnasium as gym
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    env = gym.make(env_id, actuation=actuation)
    extra = {"buffer_size": 1000} if algo in ("SAC", "TD3", "DQN") else {}
    model = getattr(sb3, algo)("MlpPolicy", env, seed=0, device="cpu", **extra)
    vn = VecNormalize(DummyVecEnv([lambda: gym.make(env_id, actuation=actuation)]), training=False)
    rng = np.random.default_rng(0)
    n = env.observation_space.shape[0]
    vn.obs_rms.mean, vn.obs_rms.var = rng.normal(0, 0.3, n), rng.uniform(0.2, 2.0, n)
    return env, model, vn


def main(argv: list[str] | None = None) -> int:
    from benchmarks.scenarios import resolve_env
    from qtoc_envs import checks, files

    ap = argparse.ArgumentParser(prog="python -m benchmarks.inference", description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=int, default=3000, help=f"timed decisions per policy, 1 … {MAX_COUNT}")
    ap.add_argument("--env", default="PMSMTorque")
    args = ap.parse_args(argv)
    try:
        checks.integer("--decisions", args.decisions, 1, MAX_COUNT)
        env_id = resolve_env(args.env)
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    return files.exit_status(lambda: _table(env_id, args.decisions))       # Ctrl-C: 130


def _table(env_id: str, decisions: int) -> None:
    """The command line's table: each of :data:`ALGOS` timed ``decisions`` times on ``env_id``."""
    from agents.export import export

    print(f"| algo | actuation | layers | SB3 predict median / p99 [µs] | export median / p99 [µs] | speed-up | "
          f"RTF SB3 | RTF export | h [µs] |\n|---|---|---|---|---|---|---|---|---|")
    for algo, actuation in ALGOS:
        env, model, vn = _models(env_id, algo, actuation)
        pol = export(model, vn)
        h = env.unwrapped.core.h * 1e6
        a = _time_policy(env, _SB3Normalized(model, vn), decisions, 60.0)
        b = _time_policy(env, pol, decisions, 60.0)
        layers = "-".join(str(w.shape[0]) for w in pol.weights)
        print(f"| {algo} | {actuation} | {layers} | {a['median_us']:.1f} / {a['p99_us']:.1f} | "
              f"{b['median_us']:.2f} / {b['p99_us']:.2f} | {a['median_us'] / b['median_us']:.0f}× | "
              f"{h / a['median_us']:.2f} | {h / b['median_us']:.1f} | {h:.1f} |", flush=True)
        env.close()
    print(f"\n{env_id}, thesis step, {decisions} decisions each, one thread", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
