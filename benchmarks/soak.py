"""Soak run of the native vector env: ``python -m benchmarks.soak [--steps N] [--envs N] [--json PATH]``.

For every registered id and both actuations, ``gym.make_vec(id, num_envs=N, actuation=...)``
runs ``--steps`` env-steps (default 10⁷) with seeded uniform random actions, the vector env's
autoreset, and every ``--reset-every`` steps an explicit reset of a random ~5 % of the
sub-envs (half of them into a random named scenario). Per run it reports:

* env-steps and finished episodes;
* ``nan``/``inf``: the count of NaN and of infinite values seen in the observations, rewards
  and every numeric info array (must be 0);
* ``max |state|`` per state variable (``infos["state"]``, SI units, electrical rad and rad/s);
* the resident set size (``/proc/self/statm``) before the env is built and after the run, and
  the process's peak RSS (``getrusage``), in MiB;
* wall-clock and CPU time of the run.

Single-threaded; the figures of one run are in ``benchmarks/README.md``.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import qtoc_envs
from qtoc_envs import checks
from qtoc_envs.vector import MAX_NUM_ENVS

ACTUATIONS = ("finite", "continuous")
#: Most env-steps per run (``--steps``; also the most vector steps between resets): the largest
#: count a float64 holds exactly, far beyond any run's time.
MAX_STEPS = 2 ** 53


def rss_mib() -> float:
    """The current resident set size [MiB] (Linux ``/proc``; elsewhere the peak from getrusage)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2 ** 20
    except (OSError, ValueError, IndexError):
        return peak_rss_mib()


def peak_rss_mib() -> float:
    """The process's peak resident set size [MiB] (``ru_maxrss`` is KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _count_bad(value, counts: list[int]) -> None:
    """Add the NaN and inf counts of a numeric array or (nested) info dict to ``counts``."""
    if isinstance(value, dict):
        for v in value.values():
            _count_bad(v, counts)
    elif isinstance(value, np.ndarray) and value.dtype.kind in "fc":
        counts[0] += int(np.count_nonzero(np.isnan(value)))
        counts[1] += int(np.count_nonzero(np.isinf(value)))


def soak(env_id: str, actuation: str, steps: int, num_envs: int, seed: int = 0, reset_every: int = 200) -> dict:
    """One soak run (see the module docstring) of ``steps`` env-steps [-] over ``num_envs``
    sub-envs, an explicit reset every ``reset_every`` vector steps; returns its report row
    (RSS in MiB, wall and CPU time in s)."""
    rss_start = rss_mib()
    venv = gym.make_vec(env_id, num_envs=num_envs, actuation=actuation)
    core = venv.unwrapped.core
    names = core.state_names
    scenarios = tuple(core.task.scenarios)
    rng = np.random.default_rng(seed)
    counts = [0, 0]
    max_abs = dict.fromkeys(names, 0.0)
    episodes = 0
    vector_steps = math.ceil(steps / num_envs)
    wall, cpu = time.perf_counter(), time.process_time()
    obs, infos = venv.reset(seed=seed)
    _count_bad(obs, counts)
    _count_bad(infos, counts)
    for k in range(1, vector_steps + 1):
        if actuation == "finite":
            action = rng.integers(0, core.n_actions, size=num_envs)
        else:
            action = rng.uniform(-1.0, 1.0, size=(num_envs, core.action_dim))
        obs, reward, terminated, truncated, infos = venv.step(action)
        episodes += int(np.count_nonzero(terminated | truncated))
        _count_bad(obs, counts)
        _count_bad(reward, counts)
        _count_bad(infos, counts)
        for name in names:
            m = float(np.max(np.abs(infos["state"][name])))
            if m > max_abs[name]:
                max_abs[name] = m
        if k % reset_every == 0:
            mask = rng.random(num_envs) < 0.05
            mask[rng.integers(num_envs)] = True
            options = {"reset_mask": mask}
            if rng.random() < 0.5:
                options["scenario"] = scenarios[rng.integers(len(scenarios))]
            obs, infos = venv.reset(options=options)
            _count_bad(obs, counts)
            _count_bad(infos, counts)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    venv.close()
    return {"id": env_id, "actuation": actuation, "num_envs": num_envs, "env_steps": vector_steps * num_envs,
            "episodes": episodes, "nan": counts[0], "inf": counts[1], "max_abs_state": max_abs,
            "rss_start_mib": round(rss_start, 1), "rss_end_mib": round(rss_mib(), 1),
            "peak_rss_mib": round(peak_rss_mib(), 1), "wall_s": round(wall, 2), "cpu_s": round(cpu, 2)}


def markdown(rows: list[dict]) -> str:
    """The report as a Markdown table."""
    lines = ["| id | actuation | env-steps | episodes | NaN | inf | max \\|state\\| (SI) | RSS start → end "
             "[MiB] | wall [s] | CPU [s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        state = ", ".join(f"{k} {v:.3g}" for k, v in r["max_abs_state"].items())
        lines.append(f"| {r['id'].split('/')[1]} | {r['actuation']} | {r['env_steps']:,} | {r['episodes']:,} | "
                     f"{r['nan']} | {r['inf']} | {state} | {r['rss_start_mib']:.0f} → {r['rss_end_mib']:.0f} | "
                     f"{r['wall_s']:.1f} | {r['cpu_s']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.soak", description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=10_000_000, help="env-steps per id and actuation (default 1e7)")
    ap.add_argument("--envs", type=int, default=2048, help="sub-envs of the vector env (default 2048)")
    ap.add_argument("--env", nargs="+", default=None, help="ids or their short names (default: every id)")
    ap.add_argument("--actuation", nargs="+", choices=ACTUATIONS, default=list(ACTUATIONS))
    ap.add_argument("--reset-every", type=int, default=200, help="vector steps between explicit resets")
    ap.add_argument("--seed", type=int, default=0, help="seed of the actions and the first reset (>= 0)")
    ap.add_argument("--json", type=Path, default=None, help="also write the report here (a file; its folder is made)")
    args = ap.parse_args(argv)
    try:                                        # every argument before the first run
        checks.integer("--steps", args.steps, 1, MAX_STEPS)
        checks.integer("--envs", args.envs, 1, MAX_NUM_ENVS)
        checks.integer("--reset-every", args.reset_every, 1, MAX_STEPS)
        if args.seed < 0:
            raise ValueError(f"--seed: expected an integer >= 0, got {args.seed}")
        if args.json is not None:
            if args.json.is_dir():
                raise ValueError(f"--json: expected a file to write the report to, got the folder {str(args.json)!r}")
            checks.output_folder("--json", args.json.parent)
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    ids = qtoc_envs.ENV_IDS
    if args.env:
        short = {eid.split("/")[1].split("-")[0]: eid for eid in ids}
        unknown = [e for e in args.env if e not in ids and e not in short]
        if unknown:
            ap.error(f"--env: unknown {unknown}; expected some of {sorted(short)}")
        ids = tuple(short.get(e, e) for e in args.env)
    rows = []
    for eid in ids:
        for act in args.actuation:
            row = soak(eid, act, args.steps, args.envs, args.seed, args.reset_every)
            rows.append(row)
            print(f"{eid} {act}: {row['env_steps']:,} env-steps, NaN {row['nan']}, inf {row['inf']}, "
                  f"RSS {row['rss_start_mib']:.0f} → {row['rss_end_mib']:.0f} MiB, {row['wall_s']:.1f} s wall, "
                  f"{row['cpu_s']:.1f} s CPU", file=sys.stderr, flush=True)
    report = {"command": "python -m benchmarks.soak " + " ".join(argv if argv is not None else sys.argv[1:]),
              "steps": args.steps, "num_envs": args.envs, "seed": args.seed, "rows": rows}
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1))
    print(markdown(rows))
    return 0 if all(r["nan"] == 0 and r["inf"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
