"""The two commands that write run folders, ``benchmarks.run`` and ``agents.train``, on a hostile
or unlucky file system: a folder that cannot be written, a path of the wrong kind, a full disk, a
Ctrl-C during the final writes, two runs into one folder at once.

Each is a clear error naming the path (exit 2 before anything is written; exit 1 for a write
that failed mid-run, exit 130 for Ctrl-C), no part of a file under a final name or temporary file
left, and a rerun that goes on (the benchmark) or a message saying what to do (training).

Permissions: the tests that take write or read permission away run the command line in a child
process without the capabilities that let root ignore them (``setpriv``), or as it is for any
other user. A full disk is an ``OSError(ENOSPC)`` raised by ``os.replace`` (or ``os.fsync``) at
the Nth call for a file of the run folder; Ctrl-C a ``KeyboardInterrupt`` there.
"""
from __future__ import annotations

import errno
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agents.run_folder import check_finished, claim, run_files
from benchmarks import bound_cache
from benchmarks.run import main as bench_main
from qtoc_envs import files

ROOT = Path(__file__).resolve().parents[1]
MAX_TIME = 2e-3
QUICK = ["--env", "DoubleIntegrator", "--actuation", "continuous", "--max-time", str(MAX_TIME), "--jobs", "1",
         "--no-plots", "--policy", "zero"]
#: A DoubleIntegrator run of 64 steps without validation or checkpoints: vecnormalize.pkl, model.zip,
#: config.json.
TINY = ["DoubleIntegrator", "--timesteps", "64", "--n-envs", "1", "--no-progress", "--no-tensorboard",
        "--eval-freq", "0", "--checkpoint-freq", "0", "--hp", "n_steps=32", "batch_size=32", "n_epochs=1",
        "policy_kwargs=dict(net_arch=[8])"]


@pytest.fixture(scope="module")
def unprivileged() -> list[str]:
    """The prefix that runs a command line with file permissions enforced: none for a user other
    than root; for root, ``setpriv`` without CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH."""
    if os.geteuid() != 0:
        return []
    prefix = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]
    if shutil.which("setpriv") is None or subprocess.run([*prefix, "true"], capture_output=True).returncode:
        pytest.skip("running as root without setpriv: permissions are not enforced")
    return prefix


def _cli(prefix: list[str], module: str, argv: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return subprocess.run([*prefix, sys.executable, "-m", module, *argv], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


def _listing(folder: Path) -> dict[str, tuple[int, bytes | None]]:
    """Every path under ``folder`` with its mode and its bytes (None: a folder or unreadable)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        try:
            data = p.read_bytes() if p.is_file() else None
        except OSError:
            data = None
        out[str(p.relative_to(folder))] = (p.stat().st_mode, data)
    return out


def _tmp_files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith(".tmp"))


def _fail_at(monkeypatch, folder: Path, n: int, exc: BaseException, call: str = "replace") -> list[str]:
    """``os.<call>`` raises ``exc`` at its ``n``-th call for a file under ``folder`` (``replace``: the
    destination; ``fsync``: any); returns the list of those calls' files so far."""
    real = getattr(os, call)
    seen: list[str] = []

    def fake(*args, **kwargs):
        target = str(args[1]) if call == "replace" else "fd"
        if call == "fsync" or target.startswith(str(folder)):
            seen.append(target)
            if len(seen) == n:
                raise exc
        return real(*args, **kwargs)

    monkeypatch.setattr(os, call, fake)
    return seen


def _rows(out: Path) -> dict:
    skip = {"wall_s", "decision_us_median", "decision_us_p99", "rtf", "finished_at"}
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {k: {f: v for f, v in r.items() if f not in skip} for k, r in rows.items()}


# ----------------------------------------------------------------------------- benchmarks.run
def _read_only_empty(out: Path) -> None:
    out.mkdir()
    out.chmod(0o555)


def _read_only_with_results(out: Path) -> None:
    assert bench_main([*QUICK, "--out", str(out)]) == 0
    out.chmod(0o555)


def _traces_unwritable(out: Path) -> None:
    (out / "traces").mkdir(parents=True)
    (out / "traces").chmod(0o555)


def _lock_unreadable(out: Path) -> None:
    assert bench_main([*QUICK, "--out", str(out)]) == 0
    (out / ".lock").chmod(0)


def _results_unreadable(out: Path) -> None:
    assert bench_main([*QUICK, "--out", str(out)]) == 0
    (out / "results.json").chmod(0)


@pytest.mark.parametrize("setup, problem", [
    (_read_only_empty, "out: cannot write in the output folder '{out}': Permission denied"),
    (_read_only_with_results, "out: cannot write in the output folder '{out}': Permission denied"),
    (_traces_unwritable, "out: cannot write in the output folder '{out}/traces': Permission denied"),
    (_lock_unreadable, "out: cannot open the folder's lock file '{out}/.lock': Permission denied"),
    (_results_unreadable, "out: cannot read '{out}/results.json': Permission denied"),
])
def test_benchmark_into_a_folder_it_may_not_write_or_read_is_a_usage_error(tmp_path, unprivileged, setup, problem):
    """``chmod 555 DIR; python -m benchmarks.run ... --out DIR`` was a PermissionError traceback
    (exit 1): on .lock in an empty folder, on results.json.tmp after the first case in one with
    results; a traces folder it could not write made every case an error row (exit 0); a .lock of
    mode 000 was a traceback; a results.json of mode 000 was moved to results.json.damaged and the
    run went on from the backup. Each is now exit 2 naming the path, the folder as it was."""
    out = tmp_path / "o"
    setup(out)
    before = _listing(out)
    done = _cli(unprivileged, "benchmarks.run", [*QUICK, "--out", str(out)])
    out.chmod(0o755)
    assert done.returncode == 2, done.stderr[-2000:]
    assert f"error: {problem.format(out=out)}" in done.stderr and "Traceback" not in done.stderr
    assert _listing(out) == before


@pytest.mark.parametrize("make, problem", [
    (lambda p: p.write_text("x"), "it is a file"),
    (lambda p: p.symlink_to(p.with_name("nothing")), "it is a symbolic link to '{missing}', which does not exist"),
])
def test_benchmark_out_a_file_or_a_dangling_link_says_which(tmp_path, capsys, make, problem):
    """``--out FILE`` and ``--out LINK`` (to nothing) both said "File exists"."""
    out = tmp_path / "o"
    make(out)
    assert bench_main([*QUICK, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"out: cannot make the output folder '{out}': {problem.format(missing=tmp_path / 'nothing')}" in err
    assert not (tmp_path / "nothing").exists()


@pytest.mark.parametrize("n", range(1, 10))
def test_a_full_disk_at_any_write_of_a_benchmark_is_an_error_naming_the_file_and_the_rerun_goes_on(
        tmp_path, monkeypatch, capsys, n):
    """``os.replace`` raising ENOSPC at the Nth file of a run (results.json, .csv, .md, the trace,
    the backup) was an OSError traceback, left results.json.bak.tmp (a failed write after the
    backup made backup and results.json one file, which rename then does not move) and the trace's
    .tmp. Now: exit 1 naming the file, or (the trace) that case an error row, no .tmp, and the
    rerun ends with the rows of a run without the failure."""
    reference = tmp_path / "reference"
    assert bench_main([*QUICK, "--out", str(reference)]) == 0
    out = tmp_path / "o"
    seen = _fail_at(monkeypatch, out, n, OSError(errno.ENOSPC, "No space left on device"))
    rc = bench_main([*QUICK, "--out", str(out)])
    err = capsys.readouterr().err
    failed = seen[n - 1] if len(seen) >= n else None
    monkeypatch.undo()
    assert "Traceback" not in err and _tmp_files(out) == []
    if failed is None or failed.endswith(".npz"):        # the trace: that case is an error row, rerun next time
        assert rc == 0
    else:
        assert rc == 1
        assert f"error: '{failed}': No space left on device" in err and "run the same command again" in err
    assert bench_main([*QUICK, "--out", str(out)]) == 0
    assert _rows(out) == _rows(reference)


@pytest.mark.parametrize("n", [6, 10])
def test_ctrl_c_during_the_final_writes_of_a_benchmark_leaves_whole_files(tmp_path, monkeypatch, capsys, n):
    """Ctrl-C inside a write, here at the Nth ``os.replace``: at results.json after the backup (6)
    it left results.json.bak.tmp, in the save at the end (10) results.json.tmp. Now exit 130, no
    .tmp, and the rerun completes."""
    out = tmp_path / "o"
    _fail_at(monkeypatch, out, n, KeyboardInterrupt())
    assert bench_main([*QUICK, "--out", str(out)]) == 130
    monkeypatch.undo()
    assert "interrupted" in capsys.readouterr().err and _tmp_files(out) == []
    json.loads((out / "results.json").read_text())
    assert bench_main([*QUICK, "--out", str(out)]) == 0 and len(_rows(out)) == 1


def test_a_full_disk_while_fsyncing_names_the_file(tmp_path, monkeypatch, capsys):
    """ENOSPC from ``fsync`` (a write error names no file) was reported without the file."""
    out = tmp_path / "o"
    _fail_at(monkeypatch, out, 1, OSError(errno.ENOSPC, "No space left on device"), call="fsync")
    assert bench_main([*QUICK, "--out", str(out)]) == 1
    monkeypatch.undo()
    assert f"error: '{out / 'results.json'}': No space left on device" in capsys.readouterr().err
    assert _tmp_files(out) == []


def test_a_bound_cache_that_cannot_be_written_keeps_the_bound(tmp_path, monkeypatch, capsys):
    """``QTOC_BOUNDS_CACHE`` read-only (or full): every case's bound was recorded as an error (the
    PermissionError of the cache's temporary file), though it had been solved. Now the bound is
    kept, with one warning naming the cache file."""
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("QTOC_BOUNDS_CACHE", str(tmp_path / "file" / "cache"))    # cannot be made, root or not
    monkeypatch.setattr(bound_cache, "_UNWRITABLE", set())
    out = tmp_path / "o"
    argv = ["--suite", "random", "--cases", "2", "--env", "DoubleIntegrator", "--actuation", "continuous",
            "--max-time", str(MAX_TIME), "--jobs", "1", "--policy", "zero", "--out", str(out)]
    assert bench_main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("cannot write this bound cache entry") == 1 and str(tmp_path / "file" / "cache") in err
    bounds = json.loads((out / "results.json").read_text())["bounds"]
    assert len(bounds) == 2 and all(b.get("error") is None and b["t_min_band"] > 0 for b in bounds.values())


def test_a_full_disk_while_plotting_leaves_no_part_of_a_png(tmp_path, monkeypatch, capsys):
    """The plots were written straight to their final names (``savefig(path)``): a full disk or a
    kill left part of a PNG there. Now each is written atomically; the error names it (exit 1)."""
    pytest.importorskip("matplotlib")
    out = tmp_path / "o"
    argv = [a for a in QUICK if a != "--no-plots"] + ["--out", str(out)]
    seen = _fail_at(monkeypatch, out / "plots", 1, OSError(errno.ENOSPC, "No space left on device"))
    assert bench_main(argv) == 1
    monkeypatch.undo()
    assert f"error: '{seen[0]}': No space left on device" in capsys.readouterr().err
    assert seen[0].endswith(".png") and not Path(seen[0]).exists() and _tmp_files(out) == []
    assert bench_main(argv) == 0 and Path(seen[0]).stat().st_size > 0


# ----------------------------------------------------------------------------- agents.train
def test_two_trainings_into_one_folder_the_second_is_refused(tmp_path, capsys):
    """``python -m agents.train ... --out DIR & python -m agents.train ... --out DIR`` started
    within a second: both trained (the folder was empty when each checked it), and the folder
    ended with the evaluations of both, the best model of one and the config.json of the other,
    vouching for all of it. Now the folder is locked while a run writes it: the second is exit 2
    naming the first's pid, and writes nothing."""
    pytest.importorskip("stable_baselines3")
    from agents.train import main as train_main

    out = tmp_path / "run"
    with claim("out", out):                            # the first run, training
        assert sorted(os.listdir(out)) == [".lock"]
        assert train_main([*TINY, "--out", str(out)]) == 2
        assert (f"error: out: '{out}': another training run (pid {os.getpid()}) is writing there"
                in capsys.readouterr().err)
        assert sorted(os.listdir(out)) == [".lock"]
        (out / "model.zip").write_bytes(b"")           # what it wrote
    assert sorted(os.listdir(out)) == ["model.zip"]    # the lock is gone with it
    with pytest.raises(ValueError, match="already holds a run"):
        with claim("out", out):                        # checked under the lock
            pass
    assert sorted(os.listdir(out)) == ["model.zip"]


def test_a_killed_writers_temporary_file_is_removed_by_the_next_training(tmp_path):
    """A training SIGKILLed inside a write left ``.model.zip.<pid>.tmp``, a run file: the folder
    was refused for good. Now the temporary file of a writer that no longer runs is not a run file
    (``run_files``), and the next run that takes the folder (``claim``) removes it; one of a
    writer that runs is, and a folder refused for it keeps both."""
    out = tmp_path / "run"
    out.mkdir()
    code = ("import sys, time; from agents.run_folder import write_atomic; "
            "write_atomic(sys.argv[1], lambda f: (f.write(b'part'), f.flush(), print('writing', flush=True), "
            "time.sleep(60)))")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out / "model.zip")], cwd=ROOT,
                            env=dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT)),
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        assert run_files(out) == [f".model.zip.{proc.pid}@{files.host()}.tmp"]       # its writer runs
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    dead = f".model.zip.{proc.pid}@{files.host()}.tmp"
    assert os.listdir(out) == [dead] and (out / dead).read_bytes() == b"part" and run_files(out) == []
    live = files.pid_tmp(out / "best_model.zip").name
    (out / live).write_bytes(b"")
    with pytest.raises(ValueError, match=rf"already holds a run \({re.escape(live)}\)"):
        with claim("out", out):
            pass
    assert sorted(os.listdir(out)) == sorted([dead, live])
    (out / live).unlink()
    with claim("out", out):
        assert os.listdir(out) == [".lock"]


def test_training_into_a_folder_it_may_not_write_is_a_usage_error(tmp_path, unprivileged):
    """``chmod 555 DIR; python -m agents.train ... --out DIR`` was a PermissionError traceback
    from evaluations.csv (exit 1). Now exit 2 naming the folder, before training."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    out.mkdir()
    out.chmod(0o555)
    done = _cli(unprivileged, "agents.train", [*TINY, "--out", str(out)])
    out.chmod(0o755)
    assert done.returncode == 2, done.stderr[-2000:]
    assert f"error: out: cannot write in the output folder '{out}': Permission denied" in done.stderr
    assert "Traceback" not in done.stderr and os.listdir(out) == []


@pytest.mark.parametrize("name, exc, rc, said", [
    ("model.zip", OSError(errno.ENOSPC, "No space left on device"), 1, "error: '{path}': No space left on device"),
    ("config.json", OSError(errno.ENOSPC, "No space left on device"), 1, "error: '{path}': No space left on device"),
    ("config.json", KeyboardInterrupt(), 130, "interrupted: "),
])
def test_a_full_disk_or_ctrl_c_in_the_final_writes_of_a_training_says_what_to_do(tmp_path, monkeypatch, capsys,
                                                                                   name, exc, rc, said):
    """ENOSPC writing model.zip or config.json was an OSError traceback, Ctrl-C there a
    KeyboardInterrupt traceback. Now exit 1 naming the file (130 for Ctrl-C), no temporary file,
    no config.json, and a message that the folder holds a run that did not finish and what to do."""
    pytest.importorskip("stable_baselines3")
    from agents.train import main as train_main

    out = tmp_path / "run"
    real = os.replace

    def fake(src, dst, *args, **kwargs):
        if Path(dst) == out / name:
            raise exc
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", fake)
    assert train_main([*TINY, "--out", str(out)]) == rc
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert said.format(path=out / name) in err and "Traceback" not in err
    assert f"{out} holds a run that did not finish (no config.json): remove it" in err
    left = sorted(os.listdir(out))
    assert "config.json" not in left and name not in left and not [n for n in left if n.startswith(".")]
    with pytest.raises(ValueError, match="training did not finish"):
        check_finished(out)


def test_config_json_a_directory_is_named_as_one(tmp_path):
    """A run folder whose config.json is a directory was "training did not finish: it holds ...,
    config.json, ... but no config.json"."""
    (tmp_path / "config.json").mkdir()
    (tmp_path / "model.zip").write_bytes(b"")
    with pytest.raises(ValueError, match=r"config.json: a directory, where agents.train writes its configuration"):
        check_finished(tmp_path)


def test_a_temporary_file_is_judged_dead_only_on_the_machine_that_wrote_it(tmp_path):
    """``.<name>.<pid>@<host>.tmp``: on a folder another machine shares (a Ray cluster's), a pid
    that does not run here says nothing of a writer there, so its file is kept and counts; a name
    without ``@<host>`` (earlier versions') is this machine's."""
    with subprocess.Popen([sys.executable, "-c", "pass"]) as proc:
        proc.wait()
    dead = proc.pid
    here, there, old = (f".model.zip.{dead}@{files.host()}.tmp", f".model.zip.{dead}@other-node.tmp",
                        f".model.zip.{dead}.tmp")
    assert files.pid_tmp(tmp_path / "model.zip").name == f".model.zip.{os.getpid()}@{files.host()}.tmp"
    assert [files.writer(n) for n in (here, there, old)] == [dead, None, dead]
    assert [files.left_by_dead(n) for n in (here, there, old)] == [True, False, True]
    for n in (here, there, old):
        (tmp_path / n).write_bytes(b"part")
    assert run_files(tmp_path) == [there]
    assert sorted(files.remove_left_by_dead(tmp_path)) == sorted([tmp_path / here, tmp_path / old])
    assert os.listdir(tmp_path) == [there]


def test_a_file_set_aside_never_overwrites_one_set_aside_before(tmp_path, monkeypatch):
    """A second damaged results.json replaced the first results.json.damaged (``os.replace``):
    ``files.set_aside`` takes the first free name, with hard links and without them."""
    path = tmp_path / "results.json"
    for k, expected in enumerate(["results.json.damaged", "results.json.damaged.2", "results.json.damaged.3"]):
        path.write_text(f"copy {k}")
        assert files.set_aside(path, ".damaged") == tmp_path / expected and not path.exists()
    (tmp_path / "results.json.damaged.5").write_text("a later one")

    def no_links(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "link", no_links)
    path.write_text("copy 3")
    assert files.set_aside(path, ".damaged") == tmp_path / "results.json.damaged.4"
    path.write_text("copy 4")
    assert files.set_aside(path, ".damaged") == tmp_path / "results.json.damaged.6"
    assert [(tmp_path / f"results.json.damaged{s}").read_text() for s in ("", ".2", ".3", ".4", ".5", ".6")] == \
        ["copy 0", "copy 1", "copy 2", "copy 3", "a later one", "copy 4"]
    monkeypatch.undo()
    with pytest.raises(FileNotFoundError, match="results.json"):
        files.set_aside(path, ".damaged")


@pytest.mark.parametrize("module, argv", [
    ("benchmarks.learning_curves", ["--zoo", str(ROOT / "agents" / "zoo")]),
    ("benchmarks.robustness", ["--env", "AbstractTwoMass"]),
    ("benchmarks.leaderboard", ["--no-zoo", "--env", "DoubleIntegrator", "--max-time", str(MAX_TIME)]),
    ("agents.zoo", ["retrain", str(ROOT / "agents" / "zoo" / "DoubleIntegrator" / "ppo" / "seed0"),
                    "--timesteps", "64"]),
    ("agents.sweep", ["--env", "DoubleIntegrator", "--algo", "ppo", "--list"]),
])
def test_an_empty_out_is_a_usage_error_not_the_working_directory(tmp_path, monkeypatch, capsys, module, argv):
    """``--out ''`` is ``Path('')``, the working directory: learning_curves drew its figures and
    reference.json there, robustness and the leaderboard their files, a zoo retrain and a sweep
    their <Env>/<algo>/seed<k>/ folders (agents.train alone refused it). Now each is a usage error
    (``checks.folder_path``) and nothing is written."""
    import importlib

    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(module).main
    try:
        rc = main([*argv, "--out", ""])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    assert "out: expected a folder path, got ''" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
