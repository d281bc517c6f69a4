"""The benchmark's own files read back (issue #12, hardening): the bound cache, results.json,
the heartbeat in .lock, the traces, and the aggregate, tables and plots command lines.

Content that is not what the runner writes is recovered from where the runner has a way
(a cache entry solved again, results.json set aside as .damaged, the heartbeat ignored, a
trace left out of the plots), with a warning naming the file; otherwise it is an error naming
the file and the field, before anything is written.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import aggregate, bound_cache, plots, tables
from benchmarks.episode import case_bound
from benchmarks.run import main, run_suite
from benchmarks.scenarios import cases
from qtoc_envs import files as qfiles

ROOT = Path(__file__).resolve().parents[1]
#: The PMSMTorque continuous step's bound, as shipped (65 samples: the thesis case).
TORQUE_ENTRY = "v4-df0a0fa63b819b9069f6.json"
MAX_TIME = 2e-3
QUICK = ["--env", "DoubleIntegrator", "--actuation", "continuous", "--max-time", str(MAX_TIME), "--jobs", "1",
         "--no-plots"]


@pytest.fixture()
def torque_cache(tmp_path, monkeypatch) -> Path:
    """A bound cache holding the PMSMTorque step's shipped entry alone (QTOC_BOUNDS_CACHE)."""
    d = tmp_path / "cache"
    d.mkdir()
    shutil.copy(ROOT / "benchmarks" / "bound_cache" / TORQUE_ENTRY, d / TORQUE_ENTRY)
    monkeypatch.setenv("QTOC_BOUNDS_CACHE", str(d))
    return d / TORQUE_ENTRY


def _edit_entry(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))       # NaN and Infinity written as JSON's extension, as json.loads reads


def _set(field, value):
    return lambda d: d["bound"].__setitem__(field, value)


@pytest.mark.parametrize("edit, problem", [
    (_set("t_min_band", math.nan), "bound.t_min_band: expected a finite number"),
    (_set("t_min_model", math.inf), "bound.t_min_model: expected a finite number"),
    (_set("t_min_band", "abc"), "bound.t_min_band: expected a real number"),
    (_set("t_min_band", -1), "bound.t_min_band: expected a number ≥ 0"),
    (_set("t_min_band", 1e-30), "bound.t_min_band: expected 0 or a time of at least"),
    (_set("t_min_band", 0.0), "bound.t_min_band: expected a positive time (the case starts outside its band)"),
    (_set("mode", "bogus"), "bound.mode: expected one of"),
    (_set("band_kind", "guess"), "bound.band_kind: expected one of"),
    (_set("lp_solves", 2.5), "bound.lp_solves: expected an integer"),
    (_set("extra", 1), "bound.extra: not a field of a bound"),
    (_set("version", 3), "version 3, expected 'all', 4"),
    (lambda d: d.__setitem__("bound", 5), "bound: expected a bound (an object of its fields)"),
    (lambda d: d.__setitem__("bound", {}), "a bound lacks the fields"),
    (lambda d: d.__setitem__("bound", [1, 2]), "bound: expected a bound (an object of its fields)"),
    (lambda d: d["inputs"].__setitem__("steps", 64), "inputs: not this case's"),
    (lambda d: d.pop("inputs"), "expected an object with the fields inputs and bound"),
])
def test_a_cache_entry_that_is_not_a_valid_bound_is_solved_again(torque_cache, capsys, edit, problem):
    """A NaN t_min_band stopped the run from saving anything ("Out of range float values are not
    JSON compliant"); "bound": 5 was an AttributeError hidden as the bound's error, {} no bound,
    "abc" a TypeError, -1 a "-1000 ms" certified bound, 1e-30 an absurd ratio. Each is now solved
    again, with a warning naming the file, and the file holds the solved bound."""
    case = cases("thesis", ["PMSMTorque"], ["continuous"])[0]
    good = json.loads(torque_cache.read_text())["bound"]
    hit = case_bound(case, "all")
    assert {k: hit[k] for k in good} == good                    # the untouched entry is read (no solve)
    _edit_entry(torque_cache, edit)
    solved = case_bound(case, "all")
    err = capsys.readouterr().err
    assert f"warning: {torque_cache}" in err and problem in err and "solved again" in err
    assert solved["t_min_band"] == good["t_min_band"] and solved["t_min_model"] == good["t_min_model"]
    assert json.loads(torque_cache.read_text())["bound"]["t_min_band"] == good["t_min_band"]
    case_bound(case, "all")
    assert capsys.readouterr().err == ""                        # the rewritten entry is valid


def test_a_cut_entry_is_solved_again_with_a_warning(torque_cache, capsys):
    case = cases("thesis", ["PMSMTorque"], ["continuous"])[0]
    text = torque_cache.read_text()
    torque_cache.write_text(text[: len(text) // 2])
    assert case_bound(case, "all")["t_min_band"] == json.loads(text)["bound"]["t_min_band"]
    assert f"{torque_cache}: unreadable" in capsys.readouterr().err


def test_the_shipped_cache_entries_are_valid():
    for path in sorted((ROOT / "benchmarks" / "bound_cache").glob("*.json")):
        data = json.loads(path.read_text())
        bound_cache.check_entry(str(path), data, data["inputs"])


def test_a_nan_in_the_cache_no_longer_stops_the_run_from_saving(torque_cache, tmp_path, capsys):
    _edit_entry(torque_cache, _set("t_min_band", math.nan))
    out = tmp_path / "o"
    assert main(["--env", "PMSMTorque", "--actuation", "continuous", "--policy", "zero", "--out", str(out),
                 "--jobs", "1", "--no-plots"]) == 0
    assert "t_min_band: expected a finite number" in capsys.readouterr().err
    bound, = json.loads((out / "results.json").read_text())["bounds"].values()
    assert bound["t_min_band"] > 0


def test_a_bound_that_raised_is_listed_in_the_errors(tmp_path, monkeypatch):
    """Every exception of a bound's solve was kept as its error and shown nowhere (a "—" in the
    tables): results.md lists it under Errors now."""
    import benchmarks.run as run

    def boom(case, mode):
        raise RuntimeError("the solver broke")
    monkeypatch.setattr(run, "case_bound", boom)
    store = run_suite("thesis", envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"],
                      out=tmp_path, max_time=MAX_TIME, plots=False)
    assert store.bounds["qtoc/DoubleIntegrator-v0|continuous|step"]["error"] == "RuntimeError: the solver broke"
    md = (tmp_path / "results.md").read_text()
    assert "## Errors" in md
    assert "* bound of `qtoc/DoubleIntegrator-v0|continuous|step`: RuntimeError: the solver broke" in md


# ----------------------------------------------------------------------------- results.json
def _one_case(out: Path) -> dict:
    return dict(envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"], out=out,
                max_time=MAX_TIME, plots=False)


def _first(d: dict, part: str) -> dict:
    return next(iter(d[part].values()))


@pytest.mark.parametrize("edit, problem", [
    (lambda d: d["rows"].__setitem__(next(iter(d["rows"])), "a row"), "expected a result row (an object"),
    (lambda d: _first(d, "rows").__setitem__("x1.band", "wide"), ".x1.band: expected a real number"),
    (lambda d: _first(d, "rows").__setitem__("x1.band", -0.1), ".x1.band: expected a positive number"),
    (lambda d: _first(d, "rows").__setitem__("t_target", math.nan), ".t_target: expected a finite number"),
    (lambda d: _first(d, "rows").__setitem__("key", "other"), ".key: expected"),
    (lambda d: _first(d, "rows").pop("policy"), "a result row lacks the fields ['policy']"),
    (lambda d: _first(d, "rows").__setitem__("status", "done"), ".status: expected one of"),
    (lambda d: d["bounds"].__setitem__(next(iter(d["bounds"])), [1, 2]), "expected a bound (an object"),
    (lambda d: _first(d, "bounds").__setitem__("mode", "bogus"), ".mode: expected one of"),
    (lambda d: _first(d, "bounds").__setitem__("t_min_band", "x"), ".t_min_band: expected a real number"),
    (lambda d: d["meta"].__setitem__("sessions_wall_s", "abc"), "meta.sessions_wall_s: expected a list"),
    (lambda d: d["meta"].__setitem__("sessions_wall_s", [1e300]), "meta.sessions_wall_s[0]: expected a number"),
    (lambda d: d.__setitem__("rows", None), "rows: expected an object"),
    (lambda d: d.__setitem__("extra", {}), "unknown fields ['extra']"),
])
def test_results_json_not_of_the_runners_shape_is_set_aside(tmp_path, capsys, edit, problem):
    """A row that is a string was an AttributeError, a band a string a TypeError, a bound a list an
    AttributeError, mode "bogus" "tuple.index(x): x not in tuple", sessions_wall_s "abc" "could not
    convert string to float": valid JSON of another shape is now read as a damaged file is (set
    aside as results.json.damaged, with a warning naming it; the run goes on from the backup)."""
    out = tmp_path / "res"
    run_suite("thesis", **_one_case(out))
    path = out / "results.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    capsys.readouterr()
    store = run_suite("thesis", **_one_case(out))
    err = capsys.readouterr().err
    assert "warning: unreadable" in err and str(path) in err and problem in err
    assert (out / "results.json.damaged").read_text() == json.dumps(data)
    tables.check_results("results.json", json.loads(path.read_text()))
    assert all(r["status"] == "ok" for r in store.rows.values()) and len(store.rows) == 1


@pytest.mark.parametrize("beat, problem", [
    ('{"pid": 1, "sessions_wall_s": [1e999]}', "sessions_wall_s[0]: expected a finite number"),
    ('{"pid": 1, "sessions_wall_s": [1e300]}', "sessions_wall_s[0]: expected a number in [0, 3.1536e+07]"),
    ('{"pid": 1, "sessions_wall_s": [-2.0]}', "sessions_wall_s[0]: expected a number in"),
    ('{"pid": 1, "sessions_wall_s": ["x"]}', "sessions_wall_s[0]: expected a real number"),
    ('{"pid": 1, "sessions_wall_s": 3}', "sessions_wall_s: expected a list"),
    ('{"pid": "me", "sessions_wall_s": [1.0]}', "pid: expected an integer"),
    ('[1, 2]', "expected an object, got list"),
    ('{"pid": 1, "sess', "unusable heartbeat"),
])
def test_an_unusable_heartbeat_is_ignored_with_a_warning(tmp_path, capsys, beat, problem):
    """[1e999] in .lock was "Out of range float values are not JSON compliant: inf" on every rerun
    (the run wrote Infinity back); [1e300] was taken as a wall time. Both are ignored now, with a
    warning naming .lock, and the folder's wall times stay finite."""
    out = tmp_path / "c"
    run_suite("thesis", **_one_case(out))
    (out / ".lock").write_text(beat)
    capsys.readouterr()
    store = run_suite("thesis", **_one_case(out))
    err = capsys.readouterr().err
    assert f"warning: {out / '.lock'}: unusable heartbeat" in err and problem in err
    sessions = json.loads((out / "results.json").read_text())["meta"]["sessions_wall_s"]
    assert len(sessions) == 2 and all(0 <= w < 60 for w in sessions) and store.meta["wall_s"] < 120
    beat = json.loads((out / ".lock").read_text())
    assert all(0 <= w < 60 for w in beat["sessions_wall_s"])


@pytest.mark.parametrize("name, kind, problem", [
    ("results.json", "dir", "results.json' is a directory"),
    ("results.md", "dir", "results.md' is a directory"),
    (".lock", "dir", ".lock' is a directory"),
    ("results.json.tmp", "dir", "results.json.tmp' is a directory"),
    ("traces", "file", "traces' is a file"),
])
def test_a_path_of_the_wrong_kind_in_the_folder_is_an_error_before_anything_runs(tmp_path, capsys, name, kind,
                                                                                   problem):
    """results.json a directory was an IsADirectoryError, traces a file a FileExistsError, .lock a
    directory an IsADirectoryError: each is now an error naming the path, and nothing is written."""
    out = tmp_path / "o"
    out.mkdir()
    (out / name).mkdir() if kind == "dir" else (out / name).write_text("")
    assert main([*QUICK, "--policy", "zero", "--out", str(out)]) == 2
    assert problem in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_plots_a_file_is_an_error_when_the_run_draws_plots(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "plots").write_text("")
    argv = ["--env", "DoubleIntegrator", "--actuation", "finite", "--policy", "zero", "--max-time", str(MAX_TIME),
            "--jobs", "1", "--out", str(out)]
    assert main(argv) == 2 and "plots' is a file" in capsys.readouterr().err
    assert main([*argv, "--no-plots"]) == 0


# ----------------------------------------------------------------------------- the command lines
@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """A thesis folder with traces (DoubleIntegrator finite: zero and fs_cost) and a random one
    (DoubleIntegrator continuous, 2 cases, zero)."""
    root = tmp_path_factory.mktemp("folders")
    run_suite("thesis", envs=["DoubleIntegrator"], actuations=["finite"], policy_specs=["zero", "fs_cost"],
              out=root / "thesis", max_time=MAX_TIME, plots=False)
    run_suite("random", envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"],
              out=root / "random", n_cases=2, max_time=MAX_TIME, plots=False)
    return {"thesis": root / "thesis", "random": root / "random"}


def _copy(folders, which: str, tmp_path: Path) -> Path:
    out = tmp_path / which
    shutil.copytree(folders[which], out, ignore=shutil.ignore_patterns(".lock"))
    return out


def _usage_error(entry, argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        entry(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


def _edit_results(folder: Path, edit) -> None:
    data = json.loads((folder / "results.json").read_text())
    edit(data)
    (folder / "results.json").write_text(json.dumps(data))


def _disjoint_seeds(d: dict) -> None:
    """The two random cases' rows as two seeds of one family, each on one case only."""
    rows = {}
    for k, (key, r) in enumerate(sorted(d["rows"].items())):
        policy = f"zoo/E/ppo/seed{k}"
        new = key.rsplit("|", 1)[0] + "|" + policy
        rows[new] = dict(r, key=new, policy=policy)
    d["rows"] = rows


@pytest.mark.parametrize("argv, edit, problem", [
    (["{dir}/nonexist"], None, "nonexist': expected a benchmark output folder"),
    (["{dir}/random/results.json"], None, "results.json': expected a benchmark output folder (holding "
                                          "results.json), found a file"),
    (["{dir}/random"], "cut", "results.json': unreadable"),
    (["{dir}/random", "--reps", "5"], None, "--reps: expected an integer in [10, "),
    (["{dir}/random", "--seed", "-1"], None, "--seed: expected an integer in [0, "),
    (["{dir}/random"], lambda d: _first(d, "rows").pop("case"), "a result row lacks the fields ['case']"),
    (["{dir}/random"], lambda d: d.__setitem__("rows", None), "rows: expected an object"),
    (["{dir}/random"], lambda d: _first(d, "bounds").__setitem__("t_min_band", "x"),
     ".t_min_band: expected a real number"),
    (["{dir}/random"], _disjoint_seeds, "group qtoc/DoubleIntegrator-v0 continuous random zoo/E/ppo: rows: no case "
                                        "is shared by every run of the group"),
    (["{dir}/random"], lambda d: d.__setitem__("rows", {}), "no result rows to aggregate"),
])
def test_aggregate_command_line_errors_name_the_file_field_or_group(folders, tmp_path, capsys, argv, edit, problem):
    """A missing folder, a file, a cut results.json were FileNotFoundError / NotADirectoryError /
    JSONDecodeError tracebacks, --reps 5 a late ValueError, a row without case a KeyError, rows null
    a TypeError, a string bound a TypeError, disjoint seeds an error naming no group, no rows
    "0 aggregates" and exit 0: each is a usage error now, naming what is wrong."""
    _copy(folders, "random", tmp_path)
    if edit == "cut":
        text = (tmp_path / "random" / "results.json").read_text()
        (tmp_path / "random" / "results.json").write_text(text[:100])
    elif edit is not None:
        _edit_results(tmp_path / "random", edit)
    err = _usage_error(aggregate.main, [a.replace("{dir}", str(tmp_path)) for a in argv], capsys)
    assert problem in err
    assert not (tmp_path / "random" / "aggregate.csv").exists()


def test_aggregate_command_line_writes_the_aggregates(folders, tmp_path, capsys):
    out = _copy(folders, "random", tmp_path)
    assert aggregate.main([str(out), "--reps", "100"]) == 0
    assert "1 aggregates" in capsys.readouterr().out and (out / "aggregate.csv").is_file()


@pytest.mark.parametrize("stop, rc, said", [
    (OSError(28, "No space left on device"), 1, "error: '{file}': No space left on device; "),
    (KeyboardInterrupt(), 130, "interrupted: "),
])
@pytest.mark.parametrize("which", ["aggregate", "plots"])
def test_aggregate_and_plots_a_write_that_fails_or_ctrl_c_is_an_exit_status(folders, tmp_path, capsys, monkeypatch,
                                                                            which, stop, rc, said):
    """aggregate.csv or a plot that could not be written (a full disk, a read-only folder) was an
    OSError traceback, Ctrl-C a KeyboardInterrupt traceback. Now exit 1 naming the file, 130, no
    temporary file left and no file in its place."""
    out = _copy(folders, "thesis", tmp_path)
    real = os.replace
    seen = []

    def replace(src, dst, *args, **kwargs):
        if str(dst).startswith(str(out)):
            seen.append(str(dst))
            raise stop
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    if which == "aggregate":
        got = aggregate.main([str(out), "--reps", "10"])
    else:
        got = plots.main([str(out), "--jobs", "1"])
    err = capsys.readouterr().err
    assert got == rc and said.format(file=seen[0]) in err and "Traceback" not in err
    assert sorted(p.relative_to(out) for p in out.rglob("*") if p.name != "plots") == \
        [p for p in before if p.name != "plots"]


def test_tables_command_line(folders, tmp_path, capsys):
    """--help was read as a folder name (FileNotFoundError), extra arguments were ignored, and a
    folder with nothing to show printed an empty table."""
    assert "usage: python -m benchmarks.tables" in _help(tables.main, capsys)
    assert "unrecognized arguments: extra" in _usage_error(tables.main, [str(folders["thesis"]), "extra"], capsys)
    assert "no finished step-scenario row" in _usage_error(tables.main, [str(folders["random"])], capsys)
    assert "expected a benchmark output folder" in _usage_error(tables.main, [str(tmp_path / "none")], capsys)
    assert tables.main([str(folders["thesis"])]) == 0
    printed = capsys.readouterr().out
    assert "| DoubleIntegrator-v0 | finite | `fs_cost` |" in printed and "`zero`" not in printed


@pytest.mark.parametrize("field, value, problem", [
    ("env", "DoubleIntegrator", ".env: expected one of ('qtoc/PMSMTorque-v0'"),
    ("actuation", "bogus", ".actuation: expected one of ('finite', 'continuous'), got 'bogus'"),
])
@pytest.mark.parametrize("entry", [tables.main, aggregate.main])
def test_a_row_of_an_unknown_env_or_actuation_is_a_usage_error(folders, tmp_path, capsys, entry, field, value,
                                                                problem):
    """A row whose env is not a registered id (``DoubleIntegrator``) or whose actuation is none of
    the two was taken by check_results: the tables printed a ValueError traceback of
    admissibility.tolerance (exit 1), the aggregate an error naming the group but not the file.
    Now both are usage errors naming results.json and the field, and nothing is written."""
    out = _copy(folders, "thesis", tmp_path)
    _edit_results(out, lambda d: _first(d, "rows").__setitem__(field, value))
    err = _usage_error(entry, [str(out), *(["--reps", "10"] if entry is aggregate.main else [])], capsys)
    assert f"results.json: rows[" in err and problem in err and "Traceback" not in err
    assert not (out / "aggregate.csv").exists()


def _help(entry, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        entry(["--help"])
    assert e.value.code == 0
    return capsys.readouterr().out


def _damage_traces(traces: Path) -> list[Path]:
    """A cut trace, an empty one and one naming an unknown env beside the good ones."""
    good = sorted(traces.glob("*.npz"))
    cut = traces / "cut.npz"
    cut.write_bytes(good[0].read_bytes()[:200])
    empty = traces / "empty.npz"
    empty.write_bytes(b"")
    with np.load(good[0]) as z:
        parts = {k: z[k] for k in z.files}
    meta = json.loads(str(parts["meta"]))
    parts["meta"] = np.array(json.dumps(dict(meta, env="qtoc/NoSuch-v0")))
    unknown = traces / "unknown.npz"
    np.savez(unknown, **parts)
    return [cut, empty, unknown]


def test_damaged_traces_are_left_out_of_the_plots_with_a_warning(folders, tmp_path, capsys):
    """A cut .npz was a BadZipFile, an empty one an EOFError, one of an unknown env a KeyError,
    each crashing the plots (and the thesis runner after its cases were saved)."""
    out = _copy(folders, "thesis", tmp_path)
    bad = _damage_traces(out / "traces")
    assert "usage: python -m benchmarks.plots" in _help(plots.main, capsys)
    assert plots.main([str(out), "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    for path in bad:
        assert f"warning: {path}: " in err
    assert "meta.env: expected a registered env id" in err
    names = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert names == ["DoubleIntegrator_finite.png", "DoubleIntegrator_finite_fs_cost.png",
                     "DoubleIntegrator_finite_zero.png"]
    for p in (out / "traces").glob("D*.npz"):
        p.unlink()
    assert "no trace that can be read" in _usage_error(plots.main, [str(out), "--jobs", "1"], capsys)
    assert "expected the traces folder of a thesis run, found nothing" in _usage_error(
        plots.main, [str(tmp_path / "none")], capsys)
    assert "jobs: expected an integer" in _usage_error(plots.main, [str(out), "--jobs", "0"], capsys)


def test_a_killed_plotters_temporary_file_is_removed_by_the_next_plots(folders, tmp_path, capsys, monkeypatch):
    """The plots were written through ``<name>.png.tmp`` (the runner's locked-folder names) though
    they are drawn outside the lock: a killed plotter's temporary file stayed in ``plots/`` for
    good. Now a PNG goes through its process's ``.<name>.png.<pid>@<host>.tmp``, and the next
    plots remove those whose writers are gone (a running writer's is kept)."""
    out = _copy(folders, "thesis", tmp_path)
    (out / "plots").mkdir()
    with subprocess.Popen([sys.executable, "-c", "pass"]) as proc:
        proc.wait()
    dead = out / "plots" / f".DoubleIntegrator_finite.png.{proc.pid}@{qfiles.host()}.tmp"
    live = qfiles.pid_tmp(out / "plots" / "Another_finite.png")          # this process runs
    dead.write_bytes(b"\x89PNG part")
    live.write_bytes(b"\x89PNG part")
    seen = []
    real = qfiles.write_atomic

    def spy(path, data, *, tmp, backup=None):
        seen.append(tmp(Path(path)).name)
        return real(path, data, tmp=tmp, backup=backup)

    monkeypatch.setattr(qfiles, "write_atomic", spy)
    assert plots.main([str(out), "--jobs", "1"]) == 0
    capsys.readouterr()
    assert not dead.exists() and live.exists()
    assert len(seen) == 3 and all(n.startswith(".") and n.endswith(f".png.{os.getpid()}@{qfiles.host()}.tmp")
                                  for n in seen)
    assert sorted(p.name for p in (out / "plots").iterdir() if p.name.endswith(".tmp")) == [live.name]


def test_the_thesis_runner_draws_its_plots_past_a_damaged_trace(folders, tmp_path, capsys):
    out = _copy(folders, "thesis", tmp_path)
    bad = _damage_traces(out / "traces")
    run_suite("thesis", envs=["DoubleIntegrator"], actuations=["finite"], policy_specs=["zero", "fs_cost"], out=out,
              max_time=MAX_TIME, plots=True, jobs=1)
    err = capsys.readouterr().err
    assert all(f"warning: {p}: " in err for p in bad)
    assert len(list((out / "plots").glob("*.png"))) == 3
