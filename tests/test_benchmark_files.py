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
import shutil
from pathlib import Path

import pytest

from benchmarks import bound_cache
from benchmarks.episode import case_bound
from benchmarks.run import main
from benchmarks.scenarios import cases

ROOT = Path(__file__).resolve().parents[1]
#: The PMSMTorque continuous step's bound, as shipped (65 samples: the thesis case).
TORQUE_ENTRY = "v4-df0a0fa63b819b9069f6.json"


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
