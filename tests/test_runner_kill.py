"""benchmarks.run killed at random points (issue 12: B8, B9, the damaged results.json).

The runner runs as ``python -m benchmarks.run --jobs 2`` in its own session, is SIGKILLed or
SIGTERMed at points drawn from a fixed-seed RNG, and is rerun each time: no process of its
session may survive it, no rerun may be refused by the folder's lock, and the rows it ends
with equal, in every column that is not a timing, those of an uninterrupted run.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks.run import Store, run_suite

ROOT = Path(__file__).resolve().parents[1]
SUITE = ["--suite", "random", "--env", "TripleIntegrator", "AbstractTwoMass", "--cases", "2",
         "--max-time", "2e-3", "--no-plots"]
#: columns that measure time (the rest of a row is deterministic)
TIMING = {"wall_s", "decision_us_median", "decision_us_p99", "rtf", "finished_at"}


def _command(out: Path, jobs: int = 2) -> list[str]:
    return [sys.executable, "-m", "benchmarks.run", *SUITE, "--jobs", str(jobs), "--out", str(out)]


def _env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    env.pop("PYTEST_XDIST_WORKER", None)
    return env


def _session(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid``, from /proc."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()      # state, ppid, pgrp, session, ...
        if int(fields[3]) == sid and fields[0] not in "ZX":
            found.append(int(d))
    return found


def _rows(out: Path) -> dict:
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {k: {f: v for f, v in r.items() if f not in TIMING} for k, r in rows.items()}


def _reference(tmp_path: Path) -> dict:
    out = tmp_path / "reference"
    run_suite("random", envs=["TripleIntegrator", "AbstractTwoMass"], n_cases=2, max_time=2e-3, out=out,
              plots=False, jobs=1)
    return _rows(out)


def _kill_and_rerun(out: Path, kills: list[tuple[int, float]]) -> list[float]:
    """Start the runner, send each (signal, delay) in turn to a fresh run, then run to the end.

    Returns the lifetimes [s] of the killed runs. Asserts that every killed run's session is
    empty within a few seconds and that every rerun gets the folder.
    """
    lifetimes = []
    for sig, delay in kills:
        proc = subprocess.Popen(_command(out), cwd=ROOT, env=_env(), start_new_session=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        start = time.monotonic()
        try:
            proc.wait(timeout=delay)
            finished = True                  # the run ended before its kill point
        except subprocess.TimeoutExpired:
            finished = False
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)   # the parent's pipes close: no worker holds them
        lifetimes.append(time.monotonic() - start)
        err = err.decode(errors="replace")
        assert "another benchmark run" not in err, err[-2000:]
        if not finished:
            if sig == signal.SIGTERM:
                assert proc.returncode in (130, -signal.SIGTERM), (proc.returncode, err[-2000:])
            else:
                assert proc.returncode == -signal.SIGKILL
        deadline = time.monotonic() + 5.0
        while _session(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _session(proc.pid) == [], f"processes of the killed runner survive: {_session(proc.pid)}"
    done = subprocess.run(_command(out), cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return lifetimes


def _kill_points(seed: int, n: int, span: float) -> list[tuple[int, float]]:
    rng = np.random.default_rng(seed)
    sigs = [signal.SIGKILL, signal.SIGTERM]
    return [(sigs[int(rng.integers(2))], float(rng.uniform(0.3, span))) for _ in range(n)]


def _heartbeat(out: Path) -> float:
    """This run's wall time so far, from the lock file's heartbeat (0 before the first)."""
    try:
        return float((json.loads((out / ".lock").read_text() or "{}").get("sessions_wall_s") or [0.0])[-1])
    except (OSError, ValueError, TypeError):
        return 0.0


def test_killed_and_rerun_ends_with_the_rows_of_an_uninterrupted_run(tmp_path):
    reference = _reference(tmp_path)
    out = tmp_path / "killed"
    out.mkdir()
    # first a run SIGKILLed once it has been working for ≥ 0.5 s (its heartbeat says so) …
    proc = subprocess.Popen(_command(out), cwd=ROOT, env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while _heartbeat(out) < 0.5 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    seen = _heartbeat(out)
    proc.kill()
    proc.wait()
    # … then both signals at points from a fixed RNG (start-up, bounds, cases), a rerun after each
    kills = [(signal.SIGTERM, 3.0)] + _kill_points(12, 2, 5.0)
    lifetimes = _kill_and_rerun(out, kills)
    assert _rows(out) == reference
    meta = json.loads((out / "results.json").read_text())["meta"]
    sessions = meta["sessions_wall_s"]
    # B9: the killed runs' time is counted: the first one's at least up to its last heartbeat
    assert sessions[0] >= seen and sum(sessions) == pytest.approx(meta["wall_s"])
    assert len(sessions) <= len(kills) + 2 and sum(sessions[1:-1]) <= sum(lifetimes)


@pytest.mark.slow
def test_killed_many_times_at_random_points(tmp_path):
    reference = _reference(tmp_path)
    for seed in range(3):
        out = tmp_path / f"killed{seed}"
        _kill_and_rerun(out, _kill_points(100 + seed, 8, 8.0))
        assert _rows(out) == reference


def test_lock_of_a_dead_run_does_not_block_and_its_time_is_counted(tmp_path):
    """B8: the lock is the kernel's (flock): a SIGKILLed holder releases it. B9: runs killed
    before they saved a case still count (their heartbeat in the lock file)."""
    code = ("import sys, time; from pathlib import Path; from benchmarks.run import Store; "
            "s = Store(Path(sys.argv[1]), {'suite': 'random', 'max_time': None, 'observation': 'full', "
            "'seed': 0, 'command': ''}); time.sleep(0.2); s.heartbeat(); print('held', flush=True); "
            "time.sleep(60)")
    meta = {"suite": "random", "max_time": None, "observation": "full", "seed": 0, "command": ""}
    for _ in range(2):
        proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, env=_env(),
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match=rf"another benchmark run \(pid {proc.pid}\)"):
            Store(tmp_path, meta)
        proc.kill()
        proc.wait()
        proc.stdout.close()
    store = Store(tmp_path, meta)
    sessions = store.meta["sessions_wall_s"]
    store.close()
    assert len(sessions) == 3 and all(w >= 0.2 for w in sessions[:2])
    assert not (tmp_path / "results.json").exists()          # neither killed run saved anything


def test_a_killed_runs_temporary_files_are_removed_by_the_next_run(tmp_path):
    """A run SIGKILLed inside a write left its temporary file (results.json.tmp, a trace's
    .npz.tmp) in the folder for good: a later run removed one only if it wrote that file again.
    Now the next run removes them once it holds the folder's lock; a run the lock refuses (the
    writer is alive) leaves them, and so does every run with the plots' and other files'."""
    code = ("import os, sys, time; from pathlib import Path; from benchmarks.run import Store; "
            "s = Store(Path(sys.argv[1]), {'suite': 'random', 'max_time': None, 'observation': 'full', "
            "'seed': 0, 'command': ''}); os.fsync = lambda fd: (print('writing', flush=True), time.sleep(60)); "
            "s.save()")
    meta = {"suite": "random", "max_time": None, "observation": "full", "seed": 0, "command": ""}
    for name in ("traces", "plots"):
        (tmp_path / name).mkdir()
    kept = [tmp_path / "plots" / "b.png.tmp", tmp_path / "notes.tmp"]
    left = [tmp_path / "results.json.tmp", tmp_path / "traces" / "a.npz.tmp"]
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        for path in kept + left[1:]:                  # (as if that run were writing these too)
            path.write_bytes(b"part")
        assert all(p.is_file() for p in kept + left)
        with pytest.raises(ValueError, match="another benchmark run"):
            Store(tmp_path, meta)
        assert all(p.is_file() for p in kept + left)
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    store = Store(tmp_path, meta)
    store.close()
    assert all(p.is_file() for p in kept) and not any(p.exists() for p in left)


@pytest.mark.parametrize("damage", ["", "{\"meta\": {\"suite\"", "\x00\x00", "[1, 2]"])
def test_damaged_results_json_goes_on_from_the_last_good_copy(tmp_path, capsys, damage):
    kwargs = dict(envs=["TripleIntegrator"], n_cases=2, max_time=2e-3, plots=False, jobs=1)
    out = tmp_path / "res"
    run_suite("random", out=out, **kwargs)
    complete = _rows(out)
    assert (out / "results.json.bak").exists()
    backup_rows = json.loads((out / "results.json.bak").read_text())["rows"]
    (out / "results.json").write_text(damage)
    capsys.readouterr()
    rerun = []
    run_suite("random", out=out, after_each=lambda k, r: rerun.append(k), **kwargs)
    err = capsys.readouterr().err
    assert f"unreadable {out / 'results.json'}" in err and "results.json.bak" in err
    assert (out / "results.json.damaged").read_text() == damage
    assert _rows(out) == complete
    assert set(rerun) == set(complete) - set(backup_rows)        # only what the copy lacked
    # both copies damaged: named, set aside, and every case rerun
    (out / "results.json").write_text(damage + " ")
    (out / "results.json.bak").write_text(damage)
    rerun.clear()
    run_suite("random", out=out, after_each=lambda k, r: rerun.append(k), **kwargs)
    err = capsys.readouterr().err
    assert "no good copy" in err and "every case is rerun" in err and "kept as results.json.damaged.2" in err
    assert set(rerun) == set(complete) and _rows(out) == complete
    # the second damaged file is set aside beside the first, which is kept
    assert (out / "results.json.damaged").read_text() == damage
    assert (out / "results.json.damaged.2").read_text() == damage + " "
