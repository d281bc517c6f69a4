"""Simulation throughput and controller decision times: ``python -m benchmarks.throughput [--quick]``.

Prints, as medians of several repeats (the machine is shared and noisy):

1. the scalar env through ``gym.make`` (finite and continuous), every id: steps/s;
2. the native vector env (``gym.make_vec``) at N = 1, 64, 1024, 4096: env-steps/s;
3. the SB3 adapter (``qtoc_envs.sb3``) at N = 64 and 4096;
3b. the cascade mode ``command="torque"`` (the thesis's inner torque loop inside the kernel at
   every sample) of the outer-loop envs at N = 64, beside the same env with ``command="voltage"``
   (``--cascade-only``: this table alone);
3c. ``params_range`` (a new plant drawn per reset, each row of the kernel on its own
   parameters) at N = 64 and in the scalar env, beside the same env without it
   (``--params-range-only``: this table alone);
4. gym-electric-motor 3.0.3 (the ``gem`` extra), when importable here or through
   ``--gem-python`` (another interpreter, e.g. a separate venv; a name or path that is no
   executable is a usage error before anything runs): Finite-SC-PMSM-v0,
   Cont-SC-PMSM-v0, Cont-SC-SCIM-v0, measured in the same run, with the ratios
   qtoc / GEM;
5. every reference controller's decision time (``predict``) per env × actuation ×
   observation mode × ``baselines.available(env)`` (without "zero"/"random"): median and
   p99 against the sampling period h, and the real-time factor h / median.

Every env is driven by the same seeded uniform random actions (sampled before the clock
starts) and reset when an episode ends, so resets are part of the figure. Rates are given
per wall-clock second and per CPU second of this process (``time.process_time``): on a
busy machine the CPU figure is close to what one idle core would give (the wall figure counts
the time other processes hold the core). Single-threaded, except the one table of the vector
env on numba's threads (wall-clock only).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from typing import Callable

import numpy as np

GEM_IDS = {"finite": "Finite-SC-PMSM-v0", "continuous": "Cont-SC-PMSM-v0", "im": "Cont-SC-SCIM-v0"}
VECTOR_SIZES = (1, 64, 1024, 4096)
#: Most scalar steps, repeats or decisions per figure (``--steps``, ``--repeats``; the
#: ``--decisions`` of ``benchmarks.inference``, the ``--steps`` of ``benchmarks.observation_check``):
#: the actions are drawn before the clock starts and held in memory, and 10⁷ steps already take
#: minutes per figure.
MAX_COUNT = 10 ** 7
SKIP_POLICIES = ("zero", "random")


# ----------------------------------------------------------------------------- timing
def _timed(run: Callable[[], int], repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) rate of ``run`` (which returns its count of steps) over repeats."""
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        n = run()
        dw, dc = time.perf_counter() - w, time.process_time() - c
        wall.append(n / dw)
        cpu.append(n / max(dc, 1e-9))
    return statistics.median(wall), statistics.median(cpu)


def _drive(env, actions: list, reset_kwargs: dict | None = None) -> Callable[[], int]:
    """A loop stepping a scalar env through ``actions``, resetting when an episode ends."""
    def run() -> int:
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()
        return len(actions)
    return run


def _actions(space, count: int, seed: int) -> list:
    space.seed(seed)
    acts = [space.sample() for _ in range(count)]
    if hasattr(space, "n"):
        acts = [int(a) for a in acts]
    return acts


# ----------------------------------------------------------------------------- qtoc
def bench_scalar(env_id: str, actuation: str, steps: int, repeats: int) -> tuple[float, float]:
    import gymnasium as gym
    import qtoc_envs  # noqa: F401
    env = gym.make(env_id, actuation=actuation)
    env.reset(seed=0)
    actions = _actions(env.action_space, steps, seed=1)
    _drive(env, actions[:200])()                    # compile / load the kernel, warm caches
    return _timed(_drive(env, actions), repeats)


def bench_vector(env_id: str, actuation: str, n: int, env_steps: int, repeats: int,
                 sb3: bool = False, **env_kwargs) -> tuple[float, float]:
    import gymnasium as gym
    import qtoc_envs  # noqa: F401
    if sb3:
        from qtoc_envs.sb3 import make_sb3_vec_env
        venv = make_sb3_vec_env(env_id, n_envs=n, actuation=actuation, **env_kwargs)
        venv.seed(0)
        venv.reset()
        space = venv.venv.action_space
    else:
        venv = gym.make_vec(env_id, num_envs=n, actuation=actuation, **env_kwargs)
        venv.reset(seed=0)
        space = venv.action_space
    steps = max(10, min(env_steps // n, 20000))
    space.seed(1)
    actions = [space.sample() for _ in range(steps)]
    step = venv.step

    def run() -> int:
        for a in actions:
            step(a)
        return steps * n

    for a in actions[:5]:
        step(a)
    return _timed(run, repeats)


def bench_cascade(env_steps: int, repeats: int) -> None:
    """Print the table of ``command="torque"`` against ``command="voltage"`` at N = 64."""
    from qtoc_envs.control.inner import CASCADE_TASKS
    print("## Cascade command='torque' (inner CS-/FS-MPC loop in the kernel), vector env N=64 (env-steps/s)")
    print(f"{'env':28s} {'actuation':11s} {'torque':>21s} {'voltage':>21s} {'ratio':>6s}")
    for env_id in CASCADE_TASKS:
        for act in ("finite", "continuous"):
            t = bench_vector(env_id, act, 64, env_steps, repeats, command="torque")
            v = bench_vector(env_id, act, 64, env_steps, repeats)
            print(f"{env_id:28s} {act:11s} {_fmt(t[0]):>10s} |{_fmt(t[1]):>10s} {_fmt(v[0]):>10s} |{_fmt(v[1]):>10s} "
                  f"{t[1] / v[1]:6.2f}")


#: The ranges of the ``params_range`` table: ±20 % on every real plant parameter of the family that
#: keeps each corner physical (the IM's L_s, L_r, L_m stay nominal: L_m is within 2 % of them).
PARAMS_RANGE_IDS = {"qtoc/PMSMSpeed-v0": ("r_s", "psi_m", "L_d", "L_q", "J_m"),
                    "qtoc/IMSpeed-v0": ("r_s", "r_r", "J_m"),
                    "qtoc/TwoMassTorsion-v0": ("motor.r_s", "motor.psi_m", "motor.L_d", "motor.L_q", "J_m", "J_l", "c"),
                    "qtoc/DoubleIntegrator-v0": ("tau0", "tau1")}


def bench_params_range(steps: int, env_steps: int, repeats: int) -> None:
    """Print the table of ``params_range`` (±20 %) against the same env without it."""
    import gymnasium as gym
    import qtoc_envs  # noqa: F401
    print("## params_range ±20 % (a plant drawn per reset) against none: scalar env (steps/s) and vector env N=64 "
          "(env-steps/s), wall | per CPU-s")
    print(f"{'env':28s} {'actuation':11s} {'scalar, range':>21s} {'scalar, none':>21s} {'N=64, range':>21s} "
          f"{'N=64, none':>21s}")
    for env_id, names in PARAMS_RANGE_IDS.items():
        spec = {n: (0.8, 1.2) for n in names}
        for act in ("finite", "continuous"):
            cells = []
            for kwargs in ({"params_range": spec}, {}):
                env = gym.make(env_id, actuation=act, **kwargs)
                env.reset(seed=0)
                actions = _actions(env.action_space, steps, seed=1)
                _drive(env, actions[:200])()
                cells.append(_timed(_drive(env, actions), repeats))
            cells += [bench_vector(env_id, act, 64, env_steps, repeats, params_range=spec),
                      bench_vector(env_id, act, 64, env_steps, repeats)]
            print(f"{env_id:28s} {act:11s} " + " ".join(f"{_fmt(w):>10s} |{_fmt(c):>10s}" for w, c in cells))


# ----------------------------------------------------------------------------- GEM
def bench_gem(steps: int, repeats: int) -> dict:
    """GEM's envs in this process: {key: (wall, cpu) steps/s}."""
    import warnings
    import gym_electric_motor as gem
    warnings.filterwarnings("ignore")
    out = {}
    for key, gem_id in GEM_IDS.items():
        env = gem.make(gem_id)
        env.reset(seed=0)
        actions = _actions(env.action_space, steps, seed=1)
        _drive(env, actions[:200])()
        out[key] = _timed(_drive(env, actions), repeats)
    return out


def gem_results(steps: int, repeats: int, gem_python: str | None) -> tuple[dict | None, str]:
    """GEM figures and where they came from (in-process, a subprocess, or why none)."""
    try:
        import gym_electric_motor  # noqa: F401
        return bench_gem(steps, repeats), "in-process (gym-electric-motor in this interpreter)"
    except ImportError:
        pass
    if gem_python is None:
        return None, "not installed (pip install -e '.[gem]', or --gem-python PATH)"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    cmd = [gem_python, "-m", "benchmarks.throughput", "--gem-only", "--steps", str(steps),
           "--repeats", str(repeats)]
    try:
        res = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
    except OSError as exc:
        return None, f"subprocess {gem_python} did not start: {exc.strerror or exc}"
    if res.returncode != 0:
        return None, f"subprocess {gem_python} failed: {res.stderr.strip().splitlines()[-1:]}"
    try:
        return {k: tuple(v) for k, v in json.loads(res.stdout.strip().splitlines()[-1]).items()}, \
            f"subprocess {gem_python}"
    except (ValueError, IndexError, AttributeError, TypeError):
        return None, f"subprocess {gem_python} printed no GEM figures: {res.stdout.strip()[-200:]!r}"


# ----------------------------------------------------------------------------- controllers
def bench_controllers(decisions: int, time_cap: float) -> list[dict]:
    """Decision time of every registered reference controller on every env it fits."""
    import gymnasium as gym
    import baselines
    import qtoc_envs  # noqa: F401
    from qtoc_envs.tasks import TASKS
    rows = []
    for env_id, task in TASKS.items():
        for actuation in ("finite", "continuous"):
            for observation in (("full",) if task.is_abstract else ("full", "measured")):
                env = gym.make(env_id, actuation=actuation, observation=observation)
                h = env.unwrapped.core.h
                for name in baselines.available(env):
                    if name in SKIP_POLICIES:
                        continue
                    row = {"env": env_id, "actuation": actuation, "observation": observation, "name": name,
                           "h_us": h * 1e6}
                    try:
                        row.update(_time_policy(env, baselines.make(name, env), decisions, time_cap))
                    except Exception as exc:  # report, do not hide: the row says what failed
                        row["error"] = f"{type(exc).__name__}: {exc}"[:120]
                    rows.append(row)
    return rows


def _time_policy(env, policy, decisions: int, time_cap: float) -> dict:
    """Up to ``decisions`` timed ``predict`` calls on the thesis step (at most ``time_cap`` [s]):
    median and p99 wall time [µs] and the median CPU time [µs] of a call, and their count."""
    from qtoc_envs import checks

    checks.integer("decisions", decisions, 1, MAX_COUNT)
    checks.real("time_cap", time_cap, positive=True)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    for _ in range(3):                               # first calls may compile or build caches
        action, _ = policy.predict(obs)
        obs, _, term, trunc, _ = env.step(action)
    times, cpu = [], []
    start = time.perf_counter()
    while len(times) < decisions and time.perf_counter() - start < time_cap:
        c0 = time.thread_time()
        t0 = time.perf_counter()
        action, _ = policy.predict(obs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            obs, _ = env.reset(options={"scenario": "step"})
            policy.reset()
    t = np.array(times) * 1e6
    return {"n": len(t), "median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
            "cpu_median_us": float(np.median(cpu) * 1e6)}


# ----------------------------------------------------------------------------- report
def _fmt(rate: float) -> str:
    return f"{rate:,.0f}"


def main(argv: list[str] | None = None) -> int:
    """The command line: 0, or 130 after Ctrl-C (one line; the tables printed so far stand).
    Not through ``qtoc_envs.files.exit_status``: ``--gem-only`` runs in gym-electric-motor's
    interpreter, which need not have qtoc's dependencies."""
    try:
        _main(argv)
    except KeyboardInterrupt:
        print("\ninterrupted: the tables printed so far stand", file=sys.stderr)
        return 130
    return 0


def _main(argv: list[str] | None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer envs, steps and repeats (about a minute)")
    ap.add_argument("--steps", type=int, default=None,
                    help=f"scalar steps per repeat, 1 … {MAX_COUNT} (default 20000; 3000 with --quick)")
    ap.add_argument("--repeats", type=int, default=None,
                    help=f"repeats per figure (median), 1 … {MAX_COUNT} (default 5; 3 with --quick)")
    ap.add_argument("--gem-python", default=os.environ.get("QTOC_GEM_PYTHON"),
                    help="interpreter with gym-electric-motor, when this one has none")
    ap.add_argument("--gem-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--no-controllers", action="store_true", help="skip the decision-time table")
    only = ap.add_mutually_exclusive_group()
    only.add_argument("--cascade-only", action="store_true", help="only the command='torque' table (N = 64)")
    only.add_argument("--params-range-only", action="store_true", help="only the params_range table")
    args = ap.parse_args(argv)
    gem_table = not (args.gem_only or args.cascade_only or args.params_range_only)
    if (gem_table and args.gem_python is not None and importlib.util.find_spec("gym_electric_motor") is None
            and shutil.which(args.gem_python) is None):          # (GEM here: gem_results does not use it)
        ap.error(f"--gem-python (or QTOC_GEM_PYTHON): expected an interpreter, got {args.gem_python!r}, which is "
                 "no executable file")
    steps = (3000 if args.quick else 20000) if args.steps is None else args.steps
    repeats = (3 if args.quick else 5) if args.repeats is None else args.repeats
    for name, value in (("--steps", steps), ("--repeats", repeats)):   # without qtoc_envs: --gem-only runs
        if not 1 <= value <= MAX_COUNT:                                   # in GEM's interpreter
            ap.error(f"{name}: expected an integer in [1, {MAX_COUNT}], got {value}")
    if args.gem_only:
        print(json.dumps(bench_gem(steps, repeats)))
        return

    import qtoc_envs
    from qtoc_envs.tasks import TASKS
    drive_ids = ("qtoc/PMSMSpeed-v0", "qtoc/IMSpeed-v0", "qtoc/TwoMassTorsion-v0")
    scalar_ids = drive_ids if args.quick else tuple(TASKS)
    vector_ids = drive_ids if args.quick else tuple(TASKS)
    sizes = (1, 64, 4096) if args.quick else VECTOR_SIZES
    env_steps = 40_000 if args.quick else 200_000
    print(f"# qtoc throughput  (python {sys.version.split()[0]}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f} at start; medians of {repeats} repeats)")
    print("# rates: wall-clock steps/s | steps per CPU-second of this process; single thread\n")
    if args.cascade_only:
        bench_cascade(env_steps, repeats)
        return
    if args.params_range_only:
        bench_params_range(steps, env_steps, repeats)
        return

    # Controllers first, in a fresh interpreter state: after the threaded vector section (and
    # GEM's imports) the same predict() calls measured ~1.7x slower in one process.
    rows = None if args.no_controllers else bench_controllers(200 if args.quick else 2000,
                                                              2.0 if args.quick else 8.0)
    gem, gem_src = gem_results(steps, repeats, args.gem_python)
    scalar = {}
    print("## Scalar env through gym.make (random actions, resets included)")
    print(f"{'env':28s} {'actuation':11s} {'steps/s':>10s} {'per CPU-s':>10s}")
    for env_id in scalar_ids:
        for act in ("finite", "continuous"):
            scalar[env_id, act] = w, c = bench_scalar(env_id, act, steps, repeats)
            print(f"{env_id:28s} {act:11s} {_fmt(w):>10s} {_fmt(c):>10s}")

    vector = {}
    print("\n## Native vector env, gym.make_vec (env-steps/s)")
    print(f"{'env':28s} {'actuation':11s} " + " ".join(f"{'N=' + str(n):>21s}" for n in sizes))
    for env_id in vector_ids:
        for act in ("finite", "continuous"):
            cells = []
            for n in sizes:
                vector[env_id, act, n] = w, c = bench_vector(env_id, act, n, env_steps, repeats)
                cells.append(f"{_fmt(w):>10s} |{_fmt(c):>10s}")
            print(f"{env_id:28s} {act:11s} " + " ".join(cells))

    from qtoc_envs import kernels
    import numba
    threads = numba.get_num_threads()
    print(f"\n## Native vector env, N=4096, kernel on {threads} numba threads (kernels.PARALLEL_MIN_ROWS=1024), "
          f"wall-clock env-steps/s")
    kernels.PARALLEL_MIN_ROWS = 1024
    try:
        for env_id in drive_ids if args.quick else tuple(t for t in TASKS if not TASKS[t].is_abstract):
            cells = [f"{act} {_fmt(bench_vector(env_id, act, 4096, env_steps, repeats)[0]):>10s}"
                     for act in ("finite", "continuous")]
            print(f"{env_id:28s} " + "   ".join(cells))
    finally:
        kernels.PARALLEL_MIN_ROWS = None

    print("\n## SB3 adapter (qtoc_envs.sb3), qtoc/PMSMSpeed-v0 continuous (env-steps/s)")
    for n in (64, 4096):
        w, c = bench_vector("qtoc/PMSMSpeed-v0", "continuous", n, env_steps, repeats, sb3=True)
        print(f"N={n:<5d} {_fmt(w):>10s} | {_fmt(c):>10s} per CPU-s")

    print()
    bench_cascade(env_steps, repeats)
    print()
    bench_params_range(steps, env_steps, repeats)

    print(f"\n## gym-electric-motor 3.0.3: {gem_src}")
    if gem is not None:
        pairs = [("finite", ("qtoc/PMSMSpeed-v0", "finite")), ("continuous", ("qtoc/PMSMSpeed-v0", "continuous")),
                 ("im", ("qtoc/IMSpeed-v0", "continuous"))]
        print(f"{'GEM env':20s} {'GEM steps/s':>12s} {'qtoc env':34s} {'scalar ×':>9s} {'N=4096 ×':>9s}")
        for key, (env_id, act) in pairs:
            gw = gem[key][0]
            qs = scalar[env_id, act][0] / gw
            qv = vector.get((env_id, act, 4096), (float("nan"),))[0] / gw
            print(f"{GEM_IDS[key]:20s} {_fmt(gw):>12s} {env_id + ' ' + act:34s} {qs:9.1f} {qv:9.0f}")
        print("(ratios of wall-clock rates measured in this run; GEM per CPU-s: "
              + ", ".join(f"{GEM_IDS[k]} {_fmt(v[1])}" for k, v in gem.items()) + ")")

    if rows is not None:
        print("\n## Reference controllers: decision time per predict() against the sampling period h")
        print("(median and p99 of the wall-clock time per call; CPU: median CPU time of the call)")
        print(f"{'env':28s} {'act':5s} {'obs':8s} {'controller':14s} {'n':>5s} {'median µs':>10s} "
              f"{'p99 µs':>9s} {'CPU µs':>7s} {'h µs':>7s} {'h/median':>9s}")
        for r in rows:
            head = f"{r['env']:28s} {r['actuation'][:4]:5s} {r['observation']:8s} {r['name']:14s}"
            if "error" in r:
                print(f"{head} error: {r['error']}")
                continue
            rtf = r["h_us"] / r["median_us"]
            print(f"{head} {r['n']:5d} {r['median_us']:10.1f} {r['p99_us']:9.1f} {r['cpu_median_us']:7.1f} "
                  f"{r['h_us']:7.2f} "
                  f"{rtf:8.2f}{'' if rtf >= 1 else ' <1'}")
    print(f"\n# load average {os.getloadavg()[0]:.1f} at the end; qtoc_envs {qtoc_envs.__file__}")


if __name__ == "__main__":
    raise SystemExit(main())
