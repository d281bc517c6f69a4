"""The pretrained zoo loads, and each agent reproduces its recorded thesis-step t_target.

Each ``agents/zoo/<Env>/<algo>/seed<k>/thesis_step.json`` was written by ``python -m agents.zoo
record``: the agent on its env's thesis step through its exported forward pass, as the
leaderboard runs it. One episode per agent (the abstract and PMSM steps take well under a
second each once the kernels are compiled).
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from agents import zoo  # noqa: E402

FOLDERS = zoo.folders()


def test_the_zoo_is_not_empty_and_every_agent_has_a_record():
    assert FOLDERS, "agents/zoo holds no run folders"
    for f in FOLDERS:
        assert (f / zoo.RECORD).is_file(), f"{f}: no {zoo.RECORD} (python -m agents.zoo record {f})"


@pytest.mark.parametrize("folder", FOLDERS, ids=[str(f.relative_to(zoo.ZOO)) for f in FOLDERS])
def test_zoo_agent_reproduces_its_thesis_step(folder):
    recorded = json.loads((folder / zoo.RECORD).read_text())
    now = zoo.thesis_step(folder)
    assert zoo.differences(recorded, now) == []
    if recorded["settled"]:
        assert now["t_target"] > 0


def test_differences_flags_a_moved_arrival_and_a_lost_settle():
    rec = {"model": "best_model.zip", "case": "step", "h": 1e-4, "t_target": 0.01, "settled": True,
           "overshoot_pct": 0.0, "violations": 0, "tripped": None}
    assert zoo.differences(rec, dict(rec, t_target=0.01 + 0.5e-4)) == []
    assert any("t_target" in d for d in zoo.differences(rec, dict(rec, t_target=0.01 + 2e-4)))
    lost = zoo.differences(rec, dict(rec, t_target=None, settled=False))
    assert any("settled" in d for d in lost) and any("t_target" in d for d in lost)


def test_check_without_a_record_names_the_command(tmp_path):
    with pytest.raises(ValueError, match="agents.zoo record"):
        zoo.check(tmp_path)


def test_table_lists_every_agent_and_the_cpu_total(tmp_path):
    todo = zoo.folders()
    text = zoo.table(todo)
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| env")]
    assert len(rows) == len(todo)
    total = sum(json.loads((f / "config.json").read_text())["cpu_seconds"] for f in todo) / 60
    assert text.rstrip().endswith(f"{len(todo)} agents, {total:.1f} CPU-min of training in total.")
    (tmp_path / "config.json").write_text((todo[0] / "config.json").read_text())
    with pytest.raises(ValueError, match="no thesis_step.json"):
        zoo.table([tmp_path])


def test_retrain_reruns_the_recorded_recipe(tmp_path):
    """The recipe includes the validation that chose the best model (here 5 cases every 250,000
    steps, not train's default of 3 every tenth of the run)."""
    src = zoo.ZOO / "AbstractTwoMass" / "ppo" / "seed0"
    out = zoo.retrain(src, tmp_path / "seed0", timesteps=512)
    old, new = (json.loads((f / "config.json").read_text()) for f in (src, out))
    assert old["validation"] == {"freq": 250000, "cases": 5, "bounds": "analytic"}
    with open(out / "evaluations.csv") as f:
        assert len(f.read().strip().splitlines()) == 1 + 5          # the end-of-training evaluation
    for key in ("env_id", "env_kwargs", "algo", "seed", "n_envs", "normalize", "validation"):
        assert new[key] == old[key], key
    assert {k: v for k, v in new["hyperparams"].items() if k != "n_timesteps"} == \
        {k: v for k, v in old["hyperparams"].items() if k != "n_timesteps"}
    assert new["timesteps"] == 512 and (out / "model.zip").is_file() and not (out / "checkpoints").exists()
    rec = json.loads((out / zoo.RECORD).read_text())
    assert rec["case"] == "step" and set(zoo.FIELDS) <= set(rec)
    with pytest.raises(ValueError, match="no config.json"):
        zoo.retrain(tmp_path / "nothing", tmp_path / "x")
    old.pop("validation")
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match="validation"):
        zoo.retrain(tmp_path / "old", tmp_path / "y")
