"""The soak benchmark (benchmarks/soak.py) on a tiny budget: every id and actuation runs, no
NaN or inf appears, and the report holds what the module docstring promises."""
from __future__ import annotations

import json

import pytest

import qtoc_envs
from benchmarks import soak
from qtoc_envs.core import DriveCore
from qtoc_envs.tasks import TASKS


def test_soak_report_is_well_formed_and_finite(tmp_path, capsys):
    out = tmp_path / "soak.json"
    assert soak.main(["--steps", "3000", "--envs", "32", "--reset-every", "10", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    rows = report["rows"]
    assert [(r["id"], r["actuation"]) for r in rows] == [(e, a) for e in qtoc_envs.ENV_IDS for a in soak.ACTUATIONS]
    for r in rows:
        assert r["nan"] == 0 and r["inf"] == 0, r
        assert r["env_steps"] >= 3000 and r["env_steps"] % 32 == 0
        names = DriveCore(TASKS[r["id"]], actuation=r["actuation"]).state_names
        assert list(r["max_abs_state"]) == list(names)
        assert all(0.0 <= v < 1e6 for v in r["max_abs_state"].values())
        assert any(v > 0 for v in r["max_abs_state"].values())
        assert r["rss_start_mib"] > 0 and r["rss_end_mib"] > 0 and r["peak_rss_mib"] > 0
        assert r["wall_s"] > 0 and r["cpu_s"] >= 0
    table = capsys.readouterr().out
    assert sum(line.startswith("| ") for line in table.splitlines()) == len(rows) + 1 and "| PMSMSpeed-v0 | continuous |" in table


def test_soak_rejects_unknown_envs(capsys):
    with pytest.raises(SystemExit):
        soak.main(["--env", "Nope", "--steps", "10"])
    assert "unknown" in capsys.readouterr().err


@pytest.mark.parametrize("extra, expected", [
    (["--actuation"], "argument --actuation: expected at least one argument"),
    (["--env"], "argument --env: expected at least one argument"),
    (["--seed", "-1"], "--seed: expected an integer >= 0, got -1"),
    (["--envs", "100000000"], "--envs: expected an integer in [1, "),
    (["--envs", "0"], "--envs: expected an integer in [1, "),
    (["--steps", "0"], "--steps: expected an integer in [1, "),
    (["--reset-every", "-2"], "--reset-every: expected an integer in [1, "),
    (["--json", "{tmp}"], "--json: expected a file to write the report to, got the folder"),
    (["--json", "{tmp}/afile/report.json"], "--json: cannot make the output folder"),
])
def test_bad_arguments_are_usage_errors_before_any_run(tmp_path, capsys, extra, expected):
    (tmp_path / "afile").write_text("")
    argv = ["--steps", "64", "--envs", "8", "--env", "PMSMTorque"] + [a.format(tmp=tmp_path) for a in extra]
    with pytest.raises(SystemExit) as exc:
        soak.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and expected in err and "PMSMTorque-v0 finite:" not in err


def test_the_json_report_goes_into_a_new_folder(tmp_path):
    out = tmp_path / "new" / "soak.json"
    assert soak.main(["--steps", "16", "--envs", "8", "--env", "PMSMTorque", "--actuation", "finite",
                      "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["id"], r["actuation"]) for r in rows] == [("qtoc/PMSMTorque-v0", "finite")]
