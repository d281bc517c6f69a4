"""The two commands that write run folders, ``benchmarks.run`` and ``agents.train``, on a hostile
or unlucky file system: a folder that cannot be written, a path of the wrong kind, a full disk, a
Ctrl-C during the final writes, two runs into one folder at once.

Each is a clear error naming the path (exit 2 before anything is written; exit 1 for a write
that failed mid-run, exit 130 for Ctrl-C), no part of a file under a final name or temporary file
left, and a rerun that goes on (the benchmark) or a message saying what to do (training).

Permissions: the tests that take write or read permission away run the command line in a child
process without the capabilities that let root ignore them (``setpriv``), or as it is for any
other user.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.run import main as bench_main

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


# ----------------------------------------------------------------------------- agents.train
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
