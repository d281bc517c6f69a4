"""The Ray backend of benchmarks.run (and agents.sweep) on one local Ray instance with 2 CPUs.

Ray starts once for the module (``ray.init(address="local", num_cpus=2, ...)``, a small
object store) and is shut down in the fixture's finaliser, which also checks that no process
of the instance outlives it. The helper module with the policy that kills its own worker is
put on the workers' ``PYTHONPATH`` through the job's runtime environment.
"""
from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import sys
import signal
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from agents import sweep as sw  # noqa: E402
from benchmarks.run import main, run_suite  # noqa: E402

# all tests of this module in one xdist worker (make test runs --dist loadgroup): Ray starts once
pytestmark = pytest.mark.xdist_group("ray")

ROOT = Path(__file__).resolve().parents[1]
#: columns that measure time (the rest of a row is deterministic); bounds: their solve times
TIMING = {"wall_s", "decision_us_median", "decision_us_p99", "rtf", "finished_at", "solve_s", "solve_cpu_s"}
GRID = dict(envs=["TripleIntegrator", "AbstractTwoMass"], n_cases=2, max_time=2e-3, plots=False)

HELPERS = '''
    import os
    import signal
    from pathlib import Path

    import numpy as np

    MARKER = Path(__file__).with_name("killed_once")

    def kill_once(env):
        """The zero input; the first predict of the session SIGKILLs its own process (marker file)."""
        space = env.action_space

        class KillOnce:
            def predict(self, obs, deterministic=True):
                if not MARKER.exists():
                    MARKER.write_text(str(os.getpid()))
                    os.kill(os.getpid(), signal.SIGKILL)
                return (1 if hasattr(space, "n") else np.zeros(space.shape, dtype=np.float32)), None

        return KillOnce()

    def refuse_trial(trial):
        """What agents.sweep.run_trial does with an argument that train refuses."""
        raise ValueError(f"hyperparameters: refused for {trial.folder}")

    def die_at_one(x):
        """x, except that x == 1 SIGKILLs its worker on every attempt and x == 2 raises."""
        if x == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        if x == 2:
            raise ValueError("two")
        return x
'''


def _descendants(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live (not zombie) descendants of ``pid`` (Linux /proc children lists)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                todo += [int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split()]
            if p != pid and Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] not in "ZX":
                out.append((p, Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")))
        except OSError:          # it ended meanwhile
            continue
    return out


@pytest.fixture(scope="module")
def local_ray(tmp_path_factory):
    """A local Ray instance of 2 CPUs; yields the helper module's folder."""
    helpers = tmp_path_factory.mktemp("ray_helpers")
    (helpers / "ray_kill_helpers.py").write_text(textwrap.dedent(HELPERS))
    sys.path.insert(0, str(helpers))
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=300 * 2**20,
             runtime_env={"env_vars": {"PYTHONPATH": str(helpers)}})
    try:
        yield helpers
    finally:
        ray.shutdown()
        sys.path.remove(str(helpers))
        deadline = time.monotonic() + 15.0
        while _descendants(os.getpid()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _descendants(os.getpid()) == [], "processes of the Ray instance outlive ray.shutdown()"


def _rows(out: Path) -> dict:
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {k: {f: v for f, v in r.items() if f not in TIMING} for k, r in rows.items()}


def _bounds(out: Path) -> dict:
    bounds = json.loads((out / "results.json").read_text())["bounds"]
    return {k: {f: v for f, v in b.items() if f not in TIMING} for k, b in bounds.items()}


def _csv(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def test_grid_on_ray_gives_the_rows_of_the_local_runner(local_ray, tmp_path):
    local = run_suite("random", out=tmp_path / "local", jobs=1, **GRID)
    on_ray = run_suite("random", out=tmp_path / "ray", backend="ray", **GRID)
    assert len(local.rows) == 24 and all(r["status"] == "ok" for r in local.rows.values())
    assert _rows(tmp_path / "ray") == _rows(tmp_path / "local")
    assert _bounds(tmp_path / "ray") == _bounds(tmp_path / "local") and len(on_ray.bounds) == 8
    assert _csv(tmp_path / "ray") == _csv(tmp_path / "local")
    # the same folder again: nothing left to do, nothing submitted, the rows unchanged
    again = run_suite("random", out=tmp_path / "ray", backend="ray", **GRID)
    assert {k: r["finished_at"] for k, r in again.rows.items()} == {k: r["finished_at"] for k, r in on_ray.rows.items()}


def test_thesis_traces_come_back_from_the_workers(local_ray, tmp_path):
    kw = dict(envs=["AbstractTwoMass"], max_time=2e-3, plots=False, bounds="analytic")
    run_suite("thesis", out=tmp_path / "local", jobs=1, **kw)
    run_suite("thesis", out=tmp_path / "ray", backend="ray", **kw)
    assert _rows(tmp_path / "ray") == _rows(tmp_path / "local")
    names = sorted(p.name for p in (tmp_path / "local" / "traces").iterdir())
    assert names and sorted(p.name for p in (tmp_path / "ray" / "traces").iterdir()) == names
    for name in names:
        a, b = np.load(tmp_path / "local" / "traces" / name), np.load(tmp_path / "ray" / "traces" / name)
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])


def test_a_killed_workers_trace_folder_is_removed_by_the_next_task(tmp_path, monkeypatch):
    """A worker wrote a row's trace into ``tempfile.TemporaryDirectory(prefix="qtoc-traces-")``: a
    worker SIGKILLed meanwhile left the folder in the node's /tmp for good. Now it is an owned
    scratch folder (``ray_backend.scratch``), and the next task on the node removes those whose
    owners are gone; its own is gone after it (no Ray needed: the task function is called here)."""
    import tempfile

    from benchmarks import ray_backend
    from benchmarks.scenarios import cases

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    root = tmp_path / "qtoc-traces"
    with subprocess.Popen([sys.executable, "-c", "pass"]) as proc:
        proc.wait()
    (root / str(proc.pid)).mkdir(parents=True)
    (root / str(proc.pid) / "trace.npz").write_bytes(b"part")
    (root / f"{proc.pid}.owner").write_text(f"{proc.pid} 12345\n")
    case = cases("thesis", ["DoubleIntegrator"], ["finite"], max_time=2e-3)[0]
    result, traces = ray_backend._run_task_shipping_traces(("row", case, "zero", "full", str(tmp_path / "out")))
    assert result[0] == "row" and result[2]["status"] == "ok"
    assert len(traces) == 1 and next(iter(traces.values()))[:2] == b"PK"           # the row's .npz
    assert list(root.iterdir()) == [] and not (tmp_path / "out").exists()


def test_a_killed_worker_task_is_retried_no_row_lost_or_duplicated(local_ray, tmp_path):
    marker = local_ray / "killed_once"
    spec = ["ray_kill_helpers:kill_once", "zero"]
    on_ray = run_suite("random", out=tmp_path / "ray", backend="ray", policy_specs=spec, **GRID)
    assert marker.exists(), "no worker was killed"
    killed = int(marker.read_text())
    assert killed != os.getpid() and not Path(f"/proc/{killed}").exists()
    # the reference, in this process, after the marker exists (the policy no longer kills)
    run_suite("random", out=tmp_path / "local", jobs=1, policy_specs=spec, **GRID)
    assert len(on_ray.rows) == 16 and all(r["status"] == "ok" for r in on_ray.rows.values())
    assert _rows(tmp_path / "ray") == _rows(tmp_path / "local")
    rows = _csv(tmp_path / "ray")
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == 16 and rows == _csv(tmp_path / "local")


def test_a_task_that_fails_every_attempt_is_reported_after_the_others(local_ray):
    import ray_kill_helpers

    from benchmarks.ray_backend import TasksFailed, map_unordered

    got = []
    with pytest.raises(TasksFailed, match="2 Ray task") as info:
        map_unordered(ray_kill_helpers.die_at_one, range(5), lambda item, value: got.append((item, value)),
                      max_retries=1)
    assert sorted(got) == [(0, 0), (3, 3), (4, 4)]
    failed = {item: exc for item, exc in info.value.failures}
    assert set(failed) == {1, 2}
    assert isinstance(failed[1], ray.exceptions.WorkerCrashedError)      # died on both attempts
    assert isinstance(failed[2], ray.exceptions.RayTaskError) and "two" in str(failed[2])
    with pytest.raises(ValueError, match="max_retries"):
        map_unordered(ray_kill_helpers.die_at_one, [0], print, max_retries=-1)


def test_command_line_backend_and_address(local_ray, tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["--suite", "random", "--env", "AbstractTwoMass", "--actuation", "finite", "--cases", "1",
            "--max-time", "2e-3", "--policy", "zero", "--out", str(out)]
    assert main(argv + ["--backend", "ray"]) == 0
    assert list(_rows(out)) == ["qtoc/AbstractTwoMass-v0|finite|seed0|zero"]
    assert "--backend ray" in json.loads((out / "results.json").read_text())["meta"]["command"]
    assert main(argv + ["--address", "auto"]) == 2
    assert "only the ray backend takes an address" in capsys.readouterr().err
    with pytest.raises(ValueError, match="backend"):
        run_suite("random", out=tmp_path / "bad", backend="dask", **GRID)


def test_the_local_runner_and_the_agents_do_not_import_ray(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        import agents.train, agents.run_folder, benchmarks.leaderboard, benchmarks.run
        from benchmarks.run import run_suite
        run_suite("random", envs=["AbstractTwoMass"], actuations=["finite"], n_cases=1, max_time=2e-3,
                  policy_specs=["zero"], out={str(tmp_path / 'out')!r}, plots=False, jobs=2)
        assert "ray" not in sys.modules, "ray was imported"
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]


# --- agents.sweep -------------------------------------------------------------------------------

TINY = dict(hp={"n_steps": 64, "policy_kwargs": "dict(net_arch=[16])"}, env_kwargs={"actuation": "continuous"},
            n_envs=4, timesteps=512, eval_freq=512, eval_cases=1, checkpoint_freq=0)


def test_sweep_trials_grid_labels_and_checks(tmp_path):
    found = sw.trials(["PMSMTorque"], ["ppo"], [0, 1], tmp_path, grid={"learning_rate": [1e-3, 3e-4]},
                      hp={"n_steps": 64})
    assert [(t.label, t.seed, t.hp) for t in found] == [
        ("ppo-learning_rate=0.001", 0, {"n_steps": 64, "learning_rate": 1e-3}),
        ("ppo-learning_rate=0.001", 1, {"n_steps": 64, "learning_rate": 1e-3}),
        ("ppo-learning_rate=0.0003", 0, {"n_steps": 64, "learning_rate": 3e-4}),
        ("ppo-learning_rate=0.0003", 1, {"n_steps": 64, "learning_rate": 3e-4})]
    assert found[0].folder == str(tmp_path / "PMSMTorque" / "ppo-learning_rate=0.001" / "seed0")
    assert [t.label for t in sw.trials(["PMSMTorque"], ["ppo", "a2c"], [0], tmp_path)] == ["ppo", "a2c"]
    for bad, match in ((dict(grid={"learning_rate": 1e-3}), "grid learning_rate"),
                       (dict(grid={"n_steps": [8]}, hp={"n_steps": 64}), "also fixed"),
                       (dict(seeds=[0, 0]), "seeds"), (dict(algos=["nope"]), "nope"), (dict(envs=[]), "envs"),
                       (dict(threads=0), "threads")):
        kw = {"envs": ["PMSMTorque"], "algos": ["ppo"], "seeds": [0], **bad}
        with pytest.raises(ValueError, match=match):
            sw.trials(kw.pop("envs"), kw.pop("algos"), kw.pop("seeds"), tmp_path, **kw)
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "model.zip").write_bytes(b"")
    assert not sw.finished(partial)                     # no config.json: the run did not end
    (partial / "config.json").write_text("{")
    assert not sw.finished(partial)


def _kill_first_trial(found: list, stop: threading.Event) -> None:
    """SIGKILL the first Ray worker of this process's instance seen running a trial (once)."""
    while not stop.is_set():
        for pid, cmd in _descendants(os.getpid()):
            if cmd.startswith("ray::run_trial"):
                os.kill(pid, signal.SIGKILL)
                found.append(pid)
                return
        time.sleep(0.05)


def test_sweep_retries_a_killed_trial_skips_finished_ones_and_feeds_the_leaderboard(local_ray, tmp_path):
    from benchmarks import leaderboard as lb

    out = tmp_path / "sweep"
    found = sw.trials(["PMSMTorque"], ["ppo", "a2c"], [0, 1], out, **TINY)
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(target=_kill_first_trial, args=(killed, stop), daemon=True)
    killer.start()
    try:
        entries = sw.sweep(found, out)
    finally:
        stop.set()
        killer.join()
    assert killed, "no trial's worker was killed"
    assert [e["status"] for e in entries.values()] == ["trained"] * 4
    folders = sorted(str(p) for p in out.glob("PMSMTorque/*/seed*"))
    assert folders == sorted(t.folder for t in found) and all(sw.finished(f) for f in folders)
    for t in found:
        cfg = json.loads((Path(t.folder) / "config.json").read_text())
        assert (cfg["algo"], cfg["seed"], cfg["timesteps"]) == (t.algo, t.seed, 512)
    manifest = json.loads((out / sw.MANIFEST).read_text())["trials"]
    assert sorted(m["folder"] for m in manifest) == sorted(folders)
    # again: every trial is finished, nothing is trained (the run folders are untouched)
    stamps = {f: (Path(f) / "model.zip").stat().st_mtime_ns for f in folders}
    again = sw.sweep(found, out)
    assert [e["status"] for e in again.values()] == ["done before"] * 4
    assert {f: (Path(f) / "model.zip").stat().st_mtime_ns for f in folders} == stamps
    # the leaderboard reads the sweep's folders as its zoo
    res = lb.run_leaderboard(out, tmp_path / "board", envs=["PMSMTorque"], actuations=["continuous"], n_cases=1,
                             reps=50, bounds="analytic", jobs=1)
    assert tmp_path / "board" / "curves" / "PMSMTorque.png" in res["files"]     # from the evaluations.csv
    assert sorted(str(r.path) for r in res["runs"]) == folders
    with open(tmp_path / "board" / "results.csv", newline="") as f:
        policies = {r["policy"] for r in csv.DictReader(f)}
    assert {lb.EXPORT + p for p in folders} <= policies
    table = (tmp_path / "board" / "leaderboard.md").read_text()
    assert "ppo (2 seeds)" in table and "a2c (2 seeds)" in table


def test_a_trial_refused_in_its_worker_is_reported_as_a_bad_argument(local_ray, tmp_path, monkeypatch, capsys):
    """A ValueError inside a trial is the same on every run: the message says so, not 'retry', the
    exit status is 2, and sweep.json holds the error without the traceback's colour codes."""
    import ray_kill_helpers

    monkeypatch.setattr(sw, "run_trial", ray_kill_helpers.refuse_trial)
    out = tmp_path / "sweep"
    args = ["--env", "PMSMTorque", "--algo", "ppo", "--seed", "0", "--out", str(out), "--timesteps", "64"]
    assert sw.main(args) == 2
    err = capsys.readouterr().err
    assert "the same on every run: fix the trial's arguments" in err and "retry" not in err
    [entry] = json.loads((out / sw.MANIFEST).read_text())["trials"]
    assert entry["status"] == "failed" and entry["deterministic"] is True
    assert entry["error"] == f"ValueError: hyperparameters: refused for {entry['folder']}"
    # a worker that died on every attempt: running it again may succeed
    from benchmarks.ray_backend import TasksFailed, map_unordered

    with pytest.raises(TasksFailed) as exc:
        map_unordered(ray_kill_helpers.die_at_one, [1], lambda i, v: None, max_retries=0)
    text, again = sw.describe_failure(exc.value.failures[0][1])
    assert again and "\x1b" not in text


SWEEP_ARGS = ["--env", "PMSMTorque", "--algo", "ppo", "--seed", "0", "--timesteps", "400000", "--hp", "n_steps=64",
              "--n-envs", "4", "--env-kwargs", "actuation=continuous", "--eval-freq", "0", "--checkpoint-freq", "0",
              "--address", "local"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_sweep_leaves_no_process_and_no_scratch_folder(tmp_path, sig):
    """A sweep driver with its own local Ray instance, signalled while its trial trains: SIGTERM
    stops it as Ctrl-C does (exit 130); after SIGKILL its reaper ends the instance's processes
    (the dashboard and runtime-env agents outlived the raylet before). Either way no process it
    started lives on, and the trial's scratch folder is gone."""
    out = tmp_path / "sweep"
    trial = sw.trials(["PMSMTorque"], ["ppo"], [0], out, hp={"n_steps": 64}, env_kwargs={"actuation": "continuous"},
                      n_envs=4, timesteps=400000, eval_freq=0, checkpoint_freq=0)[0]
    scratch = sw._scratch(trial)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    driver = subprocess.Popen([sys.executable, "-m", "agents.sweep", "--out", str(out), *SWEEP_ARGS], cwd=ROOT,
                              env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    seen: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (scratch.is_dir() and any(
                c.startswith("ray::run_trial") for c in seen.values())):
            seen.update(_descendants(driver.pid))
            assert driver.poll() is None, driver.stdout.read().decode()[-3000:]
            time.sleep(0.2)
        assert scratch.is_dir(), "the trial did not start"
        time.sleep(1.0)
        seen.update(_descendants(driver.pid))
        driver.send_signal(sig)
        rc = driver.wait(60)
        assert rc == (130 if sig == signal.SIGTERM else -signal.SIGKILL), driver.stdout.read().decode()[-3000:]
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (_alive(seen) or scratch.exists()):
            time.sleep(0.2)
        assert _alive(seen) == [] and not scratch.exists()
    finally:
        _kill_all(driver, seen)


def _kill_all(driver: subprocess.Popen, seen: dict[int, str]) -> None:
    """SIGKILL the driver and whatever of ``seen`` still runs, then reap the driver (a test's cleanup)."""
    for pid in [driver.pid] + _alive(seen):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    driver.wait()


def _alive(seen: dict[int, str]) -> list[int]:
    """The pids of ``seen`` still running as the same process (not zombies, command line unchanged)."""
    out = []
    for pid, cmd in seen.items():
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            now = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if state not in "ZX" and now == cmd:
            out.append(pid)
    return out


# --- kill safety: the reaper of benchmarks.ray_backend.session ----------------------------------

REAP_HELPERS = '''
    import os
    from pathlib import Path

    def cleanup():
        """Leave a mark that the reaper's cleanup ran."""
        Path(os.environ["REAP_MARK"]).write_text("cleaned")
'''

#: A driver under a reaper: a child that starts a grandchild (as the raylet starts workers) and
#: sleeps; prints the child's pid; with "kill" waits in the block to be killed, else leaves it.
REAP_DRIVER = '''
import subprocess, sys, time
from benchmarks.ray_backend import reaper
with reaper("reap_helpers:cleanup"):
    child = subprocess.Popen([sys.executable, "-c", "import subprocess, time; "
                              "subprocess.Popen(['sleep', '600']); time.sleep(600)"])
    print(child.pid, flush=True)
    if sys.argv[1] == "kill":
        time.sleep(600)
'''


def _reap_driver(tmp_path: Path, mode: str) -> tuple[subprocess.Popen, Path]:
    (tmp_path / "reap_helpers.py").write_text(textwrap.dedent(REAP_HELPERS))
    mark = tmp_path / "cleaned"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)]), REAP_MARK=str(mark))
    driver = subprocess.Popen([sys.executable, "-c", REAP_DRIVER, mode], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              text=True)
    return driver, mark


def test_the_reaper_ends_a_killed_drivers_processes_then_runs_its_cleanup(tmp_path):
    """SIGKILL of the driver: every process below it (the reaper's record, every 0.25 s) is
    SIGKILLed, grandchildren included, the cleanup runs, and the reaper itself ends."""
    from benchmarks.ray_backend import REAP_PERIOD_S

    driver, mark = _reap_driver(tmp_path, "kill")
    seen: dict[int, str] = {}
    try:
        int(driver.stdout.readline())
        deadline = time.monotonic() + 30
        while len(seen) < 3 and time.monotonic() < deadline:      # the reaper, the child, its child
            seen.update(_descendants(driver.pid))
            time.sleep(0.05)
        assert len(seen) == 3, seen
        time.sleep(4 * REAP_PERIOD_S)                               # the reaper has recorded them
        driver.kill()
        assert driver.wait(10) == -signal.SIGKILL
        deadline = time.monotonic() + 10
        while (_alive(seen) or not mark.exists()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _alive(seen) == [] and mark.read_text() == "cleaned"
    finally:
        _kill_all(driver, seen)


def test_the_reaper_of_a_driver_that_ends_normally_kills_nothing(tmp_path):
    """The block's end: the reaper is told so, kills nothing (here the child outlives the
    driver), runs the cleanup and ends before the block is left; a bad cleanup spec is a
    ValueError before any process starts."""
    from benchmarks.ray_backend import _start_time, reaper

    driver, mark = _reap_driver(tmp_path, "end")
    child = int(driver.stdout.readline())
    try:
        assert driver.wait(30) == 0
        assert mark.read_text() == "cleaned"
        assert _start_time(child) is not None                      # alive, not a zombie
    finally:
        with contextlib.suppress(OSError):
            os.kill(child, signal.SIGKILL)
    for bad in ("agents.sweep", "no_such_module_x:f"):
        with pytest.raises((ValueError, ImportError)):
            with reaper(bad):
                pass


RUN_ARGS = ["--suite", "random", "--env", "AbstractTwoMass", "--actuation", "finite", "--cases", "2",
            "--max-time", "2e-3", "--no-plots", "--backend", "ray"]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_ray_run_leaves_no_process_and_its_rerun_completes(tmp_path, sig):
    """``benchmarks.run --backend ray`` with its own local Ray instance, signalled while a worker
    runs a task: SIGTERM stops it as Ctrl-C does (exit 130); after SIGKILL the session's reaper
    ends the instance's processes (the dashboard and runtime-env agents outlived the driver by
    60–90 s before). Either way none of its processes lives 15 s later, and the same command
    into the same folder then runs every row."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", "benchmarks.run", *RUN_ARGS, "--out", str(out)]
    with open(tmp_path / "first.log", "w") as log:
        driver = subprocess.Popen(command, cwd=ROOT, env=env, start_new_session=True, stdout=log,
                                  stderr=subprocess.STDOUT)
    seen: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not any(c.startswith("ray::_run_task") for c in seen.values()):
            seen.update(_descendants(driver.pid))
            assert driver.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            time.sleep(0.05)
        assert any(c.startswith("ray::_run_task") for c in seen.values()), "no task started"
        seen.update(_descendants(driver.pid))
        assert any("raylet" in c for c in seen.values()) and any("gcs_server" in c for c in seen.values())
        driver.send_signal(sig)
        rc = driver.wait(60)
        assert rc == (130 if sig == signal.SIGTERM else -signal.SIGKILL), (tmp_path / "first.log").read_text()[-3000:]
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and _alive(seen):
            time.sleep(0.2)
        assert _alive(seen) == [], [seen[p] for p in _alive(seen)]
        again = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        assert again.returncode == 0, again.stderr[-3000:]
        rows = json.loads((out / "results.json").read_text())["rows"]
        assert len(rows) == 6 and all(r["status"] == "ok" for r in rows.values())
    finally:
        _kill_all(driver, seen)


def test_tasks_failed_reports_the_last_line_without_colour_codes():
    """Ray's task errors carry ANSI colour codes; TasksFailed's message (printed by the runner)
    names each failed task with the last line of its error, without them."""
    from benchmarks.ray_backend import TasksFailed

    exc = TasksFailed([("case-a", RuntimeError("Traceback …\n\x1b[36mray::task\x1b[39m\nValueError: \x1b[31mbad\x1b[0m"))])
    assert "\x1b" not in str(exc) and str(exc).endswith("RuntimeError: ValueError: bad")
