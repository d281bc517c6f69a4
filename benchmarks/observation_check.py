"""What the observation check costs: median ``predict`` time against ``act`` (the unchecked path).

    python -m benchmarks.observation_check [--steps N]

Every reference policy's ``predict`` runs :func:`baselines.registry.check_observation`
before ``act``. For a few policies this plays one episode of the env's step scenario,
then replays its observations through two fresh copies of the policy, one by ``predict``
and one by ``act``, alternating call by call, and prints the median time per call [µs]
of each and their difference, beside the env's sampling period h.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs import checks

from .throughput import MAX_COUNT

CASES = (("qtoc/PMSMTorque-v0", "finite", "full", "fs_mpc"),
         ("qtoc/PMSMSpeed-v0", "continuous", "full", "sqtoc"),
         ("qtoc/PMSMPosition-v0", "continuous", "measured", "sqtoc"),
         ("qtoc/IMSpeed-v0", "continuous", "full", "sqtoc"),
         ("qtoc/DoubleIntegrator-v0", "continuous", "full", "sqtoc"),
         ("qtoc/TripleIntegrator-v0", "continuous", "full", "sqtoc"))


def _observations(env, policy, steps: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    out = []
    for _ in range(steps):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(policy.predict(obs)[0])
        if term or trunc:
            break
    return out


def measure(env_id: str, actuation: str, observation: str, name: str, steps: int = 2000) -> dict[str, float]:
    """Median µs per call of ``predict`` and of ``act`` over the first ``steps`` (1 … ``MAX_COUNT``)
    observations of one episode."""
    checks.integer("steps", steps, 1, MAX_COUNT)
    env = gym.make(env_id, actuation=actuation, observation=observation)
    observations = _observations(env, baselines.make(name, env), steps)
    checked, unchecked = baselines.make(name, env), baselines.make(name, env)
    clock = time.perf_counter
    t_pred, t_act = np.empty(len(observations)), np.empty(len(observations))
    for k, o in enumerate(observations):
        t0 = clock()
        checked.predict(o)
        t1 = clock()
        unchecked.act(o)
        t_act[k] = clock() - t1
        t_pred[k] = t1 - t0
    env.close()
    return {"predict": 1e6 * float(np.median(t_pred)), "act": 1e6 * float(np.median(t_act)),
            "h": 1e6 * env.unwrapped.core.h, "calls": len(observations)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.observation_check", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000,
                    help=f"observations per policy, 1 … {MAX_COUNT} (one episode at most)")
    args = ap.parse_args(argv)
    try:
        checks.integer("--steps", args.steps, 1, MAX_COUNT)
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    print("| env | actuation | observation | policy | calls | predict median [µs] | act median [µs] "
          "| check [µs] | h [µs] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case in CASES:
        r = measure(*case, steps=args.steps)
        print(f"| {case[0]} | {case[1]} | {case[2]} | `{case[3]}` | {r['calls']} | {r['predict']:.2f} | "
              f"{r['act']:.2f} | {r['predict'] - r['act']:.2f} | {r['h']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
