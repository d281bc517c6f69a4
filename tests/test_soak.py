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
