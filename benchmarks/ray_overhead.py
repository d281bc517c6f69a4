"""The Ray backend against the local runner, in one process: a random suite and trivial tasks.

    python -m benchmarks.ray_overhead [--env TripleIntegrator] [--cases 10] [--max-time S]
        [--workers 2] [--trivial 2000] [--json PATH]

1. The random suite of one env (both actuations, the default policies, analytic bounds, the
   bounds cache off so every run solves the same bounds) with ``benchmarks.run.run_suite``:
   local with ``--jobs 1``, local with ``--jobs W`` (forked workers) and ``--backend ray`` on a
   new local Ray instance of W CPUs, each into a fresh folder; wall time, rows (policy runs) per
   second (median of ``--repeat`` rounds, the three interleaved in each round, with the Ray
   instance up throughout), and whether the rows equal the first run's in every non-timing
   column. Ray's start-up (``ray.init``) is timed apart; the first Ray run's time includes its
   workers' start (each imports qtoc afresh; the forked local workers inherit the parent's
   imports), the later ones reuse those workers.
2. The cost per task: ``--trivial`` no-op tasks through a forked local pool of W workers,
   through ``benchmarks.ray_backend.map_unordered`` (the Ray backend's own submit/wait loop) and
   through a plain ``ray.get`` of them all, on one local instance of W CPUs, warm (a first round
   of W tasks starts the workers).

CPU seconds are those of this process (the driver); the Ray and pool workers' are not in them.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

#: Row columns that measure time (the rest of a row is deterministic).
TIMING = {"wall_s", "decision_us_median", "decision_us_p99", "rtf", "finished_at"}


def _noop(x: int) -> int:
    return x


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _timed(call) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), _cpu()
    out = call()
    return time.perf_counter() - wall, _cpu() - cpu, out


def _rows(out: Path) -> dict:
    """The rows of ``out/results.json`` without their timing columns (NaN written as null)."""
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {k: {f: v for f, v in r.items() if f not in TIMING} for k, r in rows.items()}


def _suite(env: str, n_cases: int, max_time: float | None, workers: int, repeat: int, root: Path) -> list[dict]:
    from .ray_backend import session
    from .run import run_suite

    kw = dict(envs=[env], n_cases=n_cases, max_time=max_time, plots=False, bounds="analytic")
    runs = [("local, --jobs 1", dict(jobs=1)), (f"local, --jobs {workers}", dict(jobs=workers)),
            (f"ray, {workers} CPUs", dict(backend="ray"))]
    walls: dict[str, list[float]] = {name: [] for name, _ in runs}
    cpus: dict[str, list[float]] = {name: [] for name, _ in runs}
    n_rows: dict[str, int] = {}
    same = {name: True for name, _ in runs}
    reference = None
    init = dict(num_cpus=workers, include_dashboard=False, object_store_memory=300 * 2**20, log_to_driver=False)
    start = time.perf_counter()
    with session("local", **init):
        init_s = time.perf_counter() - start
        for r in range(repeat):           # interleaved, so that the machine's load drifts alike for all
            for i, (name, extra) in enumerate(runs):
                folder = root / f"round{r}-run{i}"
                wall, cpu, _ = _timed(lambda: run_suite("random", out=folder, **kw, **extra))
                rows = _rows(folder)
                reference = rows if reference is None else reference
                walls[name].append(wall)
                cpus[name].append(cpu)
                n_rows[name] = len(rows)
                same[name] = same[name] and rows == reference
    return [{"run": name, "rows": n_rows[name], "wall_s": walls[name], "wall_median_s": statistics.median(walls[name]),
             "driver_cpu_s": cpus[name], "rows_per_s": n_rows[name] / statistics.median(walls[name]),
             "ray_init_s": init_s if "backend" in extra else None, "same_rows": same[name]} for name, extra in runs]


def _trivial(n: int, workers: int) -> list[dict]:
    from .ray_backend import map_unordered, session
    from .workers import worker_pool

    out = []
    pool = worker_pool(workers)
    try:
        list(pool.map(_noop, range(workers)))                 # start the workers
        wall, cpu, got = _timed(lambda: list(pool.map(_noop, range(n))))
    finally:
        pool.shutdown()
    assert got == list(range(n))
    out.append({"run": f"local pool, {workers} workers", "tasks": n, "wall_s": wall, "driver_cpu_s": cpu,
                "per_task_us": 1e6 * wall / n})
    with session("local", num_cpus=workers, include_dashboard=False, object_store_memory=300 * 2**20,
                 log_to_driver=False) as ray:
        map_unordered(_noop, range(workers), lambda item, value: None)       # start the workers
        results: list[int] = []
        wall, cpu, _ = _timed(lambda: map_unordered(_noop, range(n), lambda item, value: results.append(value)))
        assert sorted(results) == list(range(n))
        out.append({"run": f"ray map_unordered, {workers} CPUs", "tasks": n, "wall_s": wall, "driver_cpu_s": cpu,
                    "per_task_us": 1e6 * wall / n})
        remote = ray.remote(num_cpus=1)(_noop)
        wall, cpu, got = _timed(lambda: ray.get([remote.remote(i) for i in range(n)]))
        assert got == list(range(n))
        out.append({"run": f"ray, plain ray.get of all, {workers} CPUs", "tasks": n, "wall_s": wall,
                    "driver_cpu_s": cpu, "per_task_us": 1e6 * wall / n})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.ray_overhead", description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="TripleIntegrator")
    ap.add_argument("--cases", type=int, default=10, help="random cases per actuation")
    ap.add_argument("--max-time", type=float, default=None, help="cap each case at this many seconds")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each suite configuration (median reported)")
    ap.add_argument("--trivial", type=int, default=2000, help="no-op tasks for the per-task cost")
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    os.environ["QTOC_BOUNDS_CACHE"] = "off"       # every run solves the same bounds (before Ray starts)
    root = Path(tempfile.mkdtemp(prefix="qtoc-ray-overhead-"))
    try:
        suite = _suite(args.env, args.cases, args.max_time, args.workers, args.repeat, root)
        trivial = _trivial(args.trivial, args.workers)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    load = os.getloadavg()[0]
    print(f"\nrandom suite, {args.env}, {args.cases} cases × 2 actuations, max_time {args.max_time} "
          f"(load average {load:.1f} on {os.cpu_count()} CPUs)")
    print("| run | rows | wall median [s] | wall of each run [s] | rows/s (median) | driver CPU median [s] | "
          "ray.init [s] | rows equal |")
    print("|---|---:|---:|---|---:|---:|---:|---|")
    for r in suite:
        init = "—" if r["ray_init_s"] is None else f"{r['ray_init_s']:.1f}"
        print(f"| {r['run']} | {r['rows']} | {r['wall_median_s']:.2f} | {', '.join(f'{w:.2f}' for w in r['wall_s'])} | "
              f"{r['rows_per_s']:.2f} | {statistics.median(r['driver_cpu_s']):.2f} | {init} | "
              f"{'yes' if r['same_rows'] else 'NO'} |")
    print(f"\ntrivial tasks ({args.trivial}, warm workers)")
    print("| run | tasks | wall [s] | per task [µs] | driver CPU [s] |")
    print("|---|---:|---:|---:|---:|")
    for r in trivial:
        print(f"| {r['run']} | {r['tasks']} | {r['wall_s']:.2f} | {r['per_task_us']:.0f} | {r['driver_cpu_s']:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"suite": suite, "trivial": trivial, "load_average": load,
                                               "argv": sys.argv[1:] if argv is None else argv}, indent=1))
    return 0 if all(r["same_rows"] for r in suite) else 1


if __name__ == "__main__":
    raise SystemExit(main())
