"""The benchmark tools' command lines on bad input: benchmarks.robustness, benchmarks.inference,
benchmarks.observation_check and benchmarks.throughput refuse a bad argument with a usage error
(exit status 2) naming it, before any run; robustness writes no NaN into its results."""
from __future__ import annotations

import csv
import math

import pytest

from benchmarks import robustness as R


def _usage_error(main, argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# ----------------------------------------------------------------------------- robustness
@pytest.mark.parametrize("extra, expected", [
    (["--factors", "1e-300"], "--factors: expected a number in [0.1, 10], got 1e-300"),
    (["--factors", "0.8", "1e300"], "--factors: expected a number in [0.1, 10]"),
    (["--factors", "nan"], "--factors: expected a finite number"),
    (["--factors", "-0.8"], "--factors: expected a number in [0.1, 10]"),
    (["--out", "{tmp}/afile"], "out: cannot make the output folder"),
    (["--jobs", "0"], "jobs: expected an integer in [1, "),
    (["--jobs", "-3"], "jobs: expected an integer in [1, "),
    (["--env", "Foo"], "--env: unknown 'Foo'"),
    (["--draws", "3"], "--draws: applies with --params-range only"),
    (["--params-range", "tau0=0.8,1.2", "--factors", "0.9"], "--factors: scales the model in the scaled-model mode"),
    (["--params-range", "tau0=0.8,1.2", "--draws", "0"], "--draws: expected an integer in [1, "),
    (["--params-range", "tau0=0.8"], "--params-range: expected NAME=LOW,HIGH"),
    (["--params-range", "tau0=0.8,1.2", "tau0=0.9,1.1"], "--params-range: 'tau0' given twice ('tau0=0.9,1.1')"),
])
def test_robustness_refuses_bad_arguments_before_any_run(tmp_path, capsys, extra, expected):
    (tmp_path / "afile").write_text("")
    argv = ["--env", "AbstractTwoMass", "--out", str(tmp_path / "rob")] + [a.format(tmp=tmp_path) for a in extra]
    assert expected in _usage_error(R.main, argv, capsys)
    assert not (tmp_path / "rob").exists()


def _row(mismatch, factor, settled, t_ms):
    return {"env": "AbstractTwoMass-v0", "actuation": "finite", "policy": "sqtoc", "mismatch": mismatch,
            "factor": factor, "status": "ok", "settled": settled, "t_target_ms": t_ms, "overshoot_pct": 0.0,
            "violations": 0, "worst_excess_pct": 0.0, "tripped": ""}


def test_robustness_writes_an_unsettled_run_as_empty_cells(tmp_path, capsys):
    """t_target of a run that does not settle is NaN or inf in the rows: the CSV has empty cells
    (benchmarks.run's convention), the table reads never, and no 'nan' is written anywhere."""
    rows = R.with_ratios([_row("none", 1.0, True, 5.16), _row("tau0", 0.8, False, math.nan),
                          _row("k_u", 0.8, False, math.inf), _row("k_d", 0.8, True, 5.42),
                          dict(_row("tau3", 0.8, False, None), status="error", error="ValueError: x")])
    R._write(tmp_path, R.OUTPUTS["scaled"], R.COLUMNS, rows, R.markdown(rows, (0.8,)), 0.0, 0.0)
    with open(tmp_path / "results.csv", newline="") as f:
        got = {r["mismatch"]: r for r in csv.DictReader(f)}
    assert got["tau0"]["t_target_ms"] == got["tau0"]["t_target_ratio"] == ""
    assert got["k_u"]["t_target_ms"] == got["k_u"]["t_target_ratio"] == ""
    assert got["tau3"]["t_target_ms"] == "" and got["tau3"]["error"] == "ValueError: x"
    assert float(got["k_d"]["t_target_ratio"]) == pytest.approx(5.42 / 5.16)
    for name in ("results.csv", "robustness.md"):
        text = (tmp_path / name).read_text().lower()
        assert "nan" not in text and "inf" not in text, name
    assert "| finite | sqtoc | 5.16 ms | never | never | 1.05 | error |" in (tmp_path / "robustness.md").read_text()
    capsys.readouterr()
    # the exact-model run does not settle: the ratio is empty, the table gives the time itself
    rows = R.with_ratios([_row("none", 1.0, False, math.nan), _row("k_d", 0.8, True, 5.42)])
    assert math.isnan(rows[1]["t_target_ratio"])
    assert "| never | 5.42 ms (exact model: never) |" in R.markdown(rows, (0.8,))


def test_robustness_draws_table_has_no_nan_where_no_draw_settles():
    rows = [dict(_row("none", 1.0, False, math.nan), draw=k, model=m, status="ok") for k in (0, 1)
            for m in ("nominal", "matched")]
    table = R.draws_markdown(rows, {"tau0": (0.8, 1.2)})
    assert "nan" not in table.lower() and "| 2 | — | — | — | 2, 2 |" in table


# ----------------------------------------------------------------------------- inference, observation check, throughput
@pytest.mark.parametrize("module, argv, expected", [
    ("inference", ["--decisions", "0"], "--decisions: expected an integer in [1, "),
    ("inference", ["--decisions", "-1"], "--decisions: expected an integer in [1, "),
    ("inference", ["--env", "Foo"], "--env: unknown 'Foo'"),
    ("observation_check", ["--steps", "0"], "--steps: expected an integer in [1, "),
    ("observation_check", ["--steps", "-1"], "--steps: expected an integer in [1, "),
    ("throughput", ["--steps", "0"], "--steps: expected an integer in [1, "),
    ("throughput", ["--repeats", "0"], "--repeats: expected an integer in [1, "),
    ("throughput", ["--quick", "--repeats", "-2"], "--repeats: expected an integer in [1, "),
    ("throughput", ["--gem-python", "/nonexistent/python"], "--gem-python (or QTOC_GEM_PYTHON): expected an "
                                                             "interpreter, got '/nonexistent/python'"),
    ("throughput", ["--gem-python", ""], "--gem-python (or QTOC_GEM_PYTHON): expected an interpreter, got ''"),
    ("throughput", ["--cascade-only", "--params-range-only"], "not allowed with argument --cascade-only"),
])
def test_timing_tools_refuse_counts_below_one(capsys, module, argv, expected):
    import importlib

    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f"benchmarks.{module}").main(argv)
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and expected in err and "|" not in out          # no table started


def test_throughput_an_interpreter_that_prints_no_gem_figures_is_reported_not_raised(tmp_path):
    """--gem-python naming a program that starts but prints no JSON (or nothing) was a
    JSONDecodeError / IndexError traceback after the controller and env tables; one that is no
    executable a FileNotFoundError (the command line now refuses it first)."""
    from benchmarks import throughput

    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\necho not json\n")
    fake.chmod(0o755)
    silent = tmp_path / "silent"
    silent.write_text("#!/bin/sh\n")
    silent.chmod(0o755)
    assert throughput.gem_results(1, 1, str(fake)) == (None, f"subprocess {fake} printed no GEM figures: 'not json'")
    assert throughput.gem_results(1, 1, str(silent)) == (None, f"subprocess {silent} printed no GEM figures: ''")
    assert throughput.gem_results(1, 1, str(tmp_path / "none"))[1].startswith(f"subprocess {tmp_path / 'none'} did "
                                                                               "not start: ")


def test_throughput_a_gem_python_it_would_not_use_is_not_refused(monkeypatch, capsys):
    """Where gym-electric-motor imports in this interpreter, ``gem_results`` uses it and never
    ``--gem-python`` (or a stale ``QTOC_GEM_PYTHON``): naming no executable then is no error (the
    run reaches its tables; stopped here at the first, the decision-time table)."""
    import importlib.util

    from benchmarks import throughput

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: object() if name == "gym_electric_motor" else real(name, *a))

    class Reached(Exception):
        pass

    def stop(*args):
        raise Reached

    monkeypatch.setattr(throughput, "bench_controllers", stop)
    with pytest.raises(Reached):
        throughput.main(["--quick", "--gem-python", "/nonexistent/python"])
    capsys.readouterr()


def test_throughput_ctrl_c_is_exit_130_without_a_traceback(capsys, monkeypatch):
    """Ctrl-C during the tables was a KeyboardInterrupt traceback."""
    from benchmarks import throughput

    def interrupt(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(throughput, "bench_cascade", interrupt)
    assert throughput.main(["--quick", "--cascade-only"]) == 130
    assert "interrupted: the tables printed so far stand" in capsys.readouterr().err


def test_inference_ctrl_c_is_exit_130_without_a_traceback(capsys, monkeypatch):
    """Ctrl-C while the models were built or timed was a KeyboardInterrupt traceback."""
    from benchmarks import inference

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(inference, "_models", interrupted)
    assert inference.main(["--decisions", "1"]) == 130
    assert capsys.readouterr().err == "\ninterrupted\n"


def test_the_timing_loop_and_the_observation_measure_check_their_counts():
    import gymnasium as gym

    import baselines
    from benchmarks import observation_check, throughput

    env = gym.make("qtoc/PMSMTorque-v0", actuation="finite")
    with pytest.raises(ValueError, match=r"decisions: expected an integer in \[1, "):
        throughput._time_policy(env, baselines.make("fs_mpc", env), 0, 1.0)
    assert throughput._time_policy(env, baselines.make("fs_mpc", env), 2, 1.0)["n"] == 2
    with pytest.raises(ValueError, match=r"steps: expected an integer in \[1, "):
        observation_check.measure("qtoc/PMSMTorque-v0", "finite", "full", "fs_mpc", steps=0)
    r = observation_check.measure("qtoc/PMSMTorque-v0", "finite", "full", "fs_mpc", steps=3)
    assert r["calls"] == 3 and all(math.isfinite(r[k]) for k in ("predict", "act", "h"))


@pytest.mark.parametrize("argv, name", [
    ([], "results.csv"),
    ([], "robustness.md"),
    ([], "results.csv.tmp"),
    (["--params-range", "tau0=0.8,1.2"], "draws.md"),
])
def test_robustness_refuses_a_folder_in_the_place_of_a_file_it_writes_before_any_run(tmp_path, capsys, monkeypatch,
                                                                                     argv, name):
    """A directory at results.csv was an IsADirectoryError traceback after every run; now a usage
    error naming the path before any run, and the folder is left as it was."""
    out = tmp_path / "rob"
    (out / name).mkdir(parents=True)
    monkeypatch.setattr(R, "_run", lambda *a: pytest.fail("a run started"))
    err = _usage_error(R.main, ["--env", "AbstractTwoMass", "--out", str(out), *argv], capsys)
    assert f"out: '{out / name}' is a directory; the robustness run writes a file there" in err
    assert [p.name for p in out.iterdir()] == [name]


def test_robustness_refuses_a_benchmark_results_folder_before_any_run(tmp_path, capsys, monkeypatch):
    """--out results/thesis replaced the benchmark's results.csv by the robustness table (its
    results.json and results.md then described another file)."""
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "results.json").write_text("{}")
    (out / "results.csv").write_text("the benchmark's rows\n")
    monkeypatch.setattr(R, "_run", lambda *a: pytest.fail("a run started"))
    err = _usage_error(R.main, ["--env", "AbstractTwoMass", "--out", str(out)], capsys)
    assert f"out: '{out}' is a benchmark results folder (results.json)" in err
    assert (out / "results.csv").read_text() == "the benchmark's rows\n"


def test_a_leaderboards_folder_is_no_other_tools_and_the_leaderboard_takes_no_other_tools(tmp_path, capsys,
                                                                                          monkeypatch):
    """The runner and robustness refused each other's folders, but a leaderboard's (its
    results.csv, aggregate.csv and leaderboard.md) was taken by both, which replaced its
    results.csv; one table of the tools' folders (``tables.RESULTS_FOLDERS``) serves all three."""
    from benchmarks import tables
    from benchmarks.leaderboard import main as leaderboard_main
    from benchmarks.run import main as run_main

    board = tmp_path / "board"
    board.mkdir()
    for name in ("results.csv", "aggregate.csv", "leaderboard.md"):
        (board / name).write_text(f"the leaderboard's {name}\n")
    monkeypatch.setattr(R, "_run", lambda *a: pytest.fail("a run started"))
    err = _usage_error(R.main, ["--env", "AbstractTwoMass", "--out", str(board)], capsys)
    assert f"out: '{board}' is a leaderboard folder (leaderboard.md): the robustness run would replace" in err
    assert run_main(["--env", "DoubleIntegrator", "--max-time", "2e-3", "--out", str(board)]) == 2
    assert f"out: '{board}' is a leaderboard folder (leaderboard.md): the benchmark would replace" in \
        capsys.readouterr().err
    robust = tmp_path / "robust"
    robust.mkdir()
    (robust / "robustness.md").write_text("| table |\n")
    assert leaderboard_main(["--env", "DoubleIntegrator", "--max-time", "2e-3", "--out", str(robust)]) == 2
    assert f"out: '{robust}' is a robustness folder (robustness.md): the leaderboard would replace" in \
        capsys.readouterr().err
    assert sorted(p.name for p in board.iterdir()) == ["aggregate.csv", "leaderboard.md", "results.csv"]
    assert sorted(p.name for p in robust.iterdir()) == ["robustness.md"]
    with pytest.raises(ValueError, match="who: expected one of"):
        tables.check_targets(board, ("results.csv",), "someone")


@pytest.mark.parametrize("stop, rc, said", [
    (OSError(28, "No space left on device"), 1, "error: '{out}/results.csv': No space left on device"),
    (KeyboardInterrupt(), 130, "interrupted: the runs are not kept"),
])
def test_robustness_a_full_disk_or_ctrl_c_at_its_writes_is_an_exit_status_naming_the_file(tmp_path, capsys,
                                                                                         monkeypatch, stop, rc, said):
    """The files were written in place with open(): a full disk was an OSError traceback that left
    a part of results.csv, Ctrl-C a KeyboardInterrupt traceback. Now each file is written
    atomically, a write that fails is exit 1 naming the file, Ctrl-C exit 130, no part of a file."""
    import os

    out = tmp_path / "rob"
    monkeypatch.setattr(R, "_run", lambda *a: [_row("none", 1.0, True, 5.16)])

    def replace(src, dst):
        raise stop

    monkeypatch.setattr(os, "replace", replace)
    assert R.main(["--env", "AbstractTwoMass", "--factors", "0.8", "--out", str(out)]) == rc
    err = capsys.readouterr().err
    assert said.format(out=out) in err and "Traceback" not in err
    assert list(out.iterdir()) == []


def test_robustness_runs_an_env_given_twice_once(tmp_path, capsys, monkeypatch):
    """--env AbstractTwoMass AbstractTwoMass-v0 ran every controller and mismatch twice (two rows
    each in results.csv and the table); benchmarks.run runs repeats once, and so does this."""
    seen = []
    monkeypatch.setattr(R, "_run", lambda fn, todo, n: seen.extend(todo) or [_row("none", 1.0, True, 5.16)])
    assert R.main(["--env", "AbstractTwoMass", "AbstractTwoMass-v0", "--factors", "0.8", "--out", str(tmp_path)]) == 0
    once = R.jobs(["qtoc/AbstractTwoMass-v0"], (0.8,))
    assert [(c.name, c.actuation, *rest) for c, *rest in seen] == [(c.name, c.actuation, *rest) for c, *rest in once]


def test_robustness_ctrl_c_stops_its_workers_without_a_traceback(tmp_path):
    """Ctrl-C (SIGINT to the process group) printed the KeyboardInterrupt traceback of the parent
    and of every spawned multiprocessing worker. Now the workers leave it to the parent
    (benchmarks.workers), which ends them: exit 130, one line, nothing written."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "rob"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.robustness", "--env", "IMSpeed", "--jobs", "2",
                             "--out", str(out)], cwd=root, env=dict(os.environ, OMP_NUM_THREADS="1"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            # SIGINT as a terminal delivers it (a test run in the background has it ignored)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    deadline = time.monotonic() + 120
    while proc.poll() is None and not children.read_text().split() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)                                   # the workers are in their first runs (seconds each)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "interrupted: the runs are not kept" in err
    assert list(out.iterdir()) == []
