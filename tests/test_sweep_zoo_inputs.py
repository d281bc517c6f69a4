"""Bad inputs of ``agents.zoo`` and ``agents.sweep``: each is a ValueError or TypeError naming the
file and field (or the argument), and a usage error (exit 2) on the command line; never another
exception, and for the sweep never after Ray started.

The zoo's cases corrupt a copy of one zoo run folder in a temporary folder (``agents/zoo`` is
never written).
"""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from agents import zoo  # noqa: E402

SOURCE = zoo.ZOO / "PMSMTorque" / "ppo" / "seed0"


@pytest.fixture
def run_copy(tmp_path) -> Path:
    """A copy of one zoo run folder at ``<tmp>/Z/PMSMTorque/ppo/seed0``."""
    dst = tmp_path / "Z" / "PMSMTorque" / "ppo" / "seed0"
    shutil.copytree(SOURCE, dst)
    return dst


def _edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


# (file, new content or a change of the parsed JSON, the field the message must name)
RECORD_CASES = [
    ("[]", "expected a JSON object"),
    ('{"t_target": "abc"}', "missing"),
    ("{", "not valid JSON"),
    ('"just a string"', "expected a JSON object"),
    (lambda d: d.update(t_target="abc"), "t_target"),
    (lambda d: d.update(t_target=-1.0), "t_target"),
    (lambda d: d.update(h=0), "h"),
    (lambda d: d.update(settled="yes"), "settled"),
    (lambda d: d.update(violations=1.5), "violations"),
    (lambda d: d.update(overshoot_pct=None), "overshoot_pct"),
    (lambda d: d.update(tripped=3), "tripped"),
    (lambda d: d.update(model=[]), "model"),
]
CONFIG_CASES = [
    ("[1]", "expected a JSON object"),
    ("{", "not valid JSON"),
    (lambda d: d.pop("cpu_seconds"), "cpu_seconds"),
    (lambda d: d.update(timesteps="x"), "timesteps"),
    (lambda d: d.update(timesteps=0), "timesteps"),
    (lambda d: d.update(cpu_seconds=-3), "cpu_seconds"),
    (lambda d: d.update(seed=-1), "seed"),
    (lambda d: d.update(env_kwargs=[1]), "env_kwargs"),
    (lambda d: d.update(env_id="qtoc/Nope-v0"), "env_id"),
]


def _corrupt(path: Path, how) -> None:
    if callable(how):
        _edit_json(path, how)
    else:
        path.write_text(how)


@pytest.mark.parametrize("how, field", RECORD_CASES, ids=[str(i) for i in range(len(RECORD_CASES))])
def test_a_broken_record_is_an_error_naming_the_file_and_field(run_copy, capsys, how, field):
    path = run_copy / zoo.RECORD
    _corrupt(path, how)
    with pytest.raises((ValueError, TypeError), match=f"{re.escape(str(path))}: .*{field}"):
        zoo.read_record(run_copy)
    with pytest.raises((ValueError, TypeError), match=re.escape(str(path))):
        zoo.table([run_copy])
    for action in ("table", "check"):
        assert zoo.main([action, str(run_copy)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: {path}: ") and field in err and "Traceback" not in err


@pytest.mark.parametrize("how, field", CONFIG_CASES, ids=[str(i) for i in range(len(CONFIG_CASES))])
def test_a_broken_config_is_an_error_naming_the_file_and_field(run_copy, capsys, how, field):
    path = run_copy / "config.json"
    _corrupt(path, how)
    assert zoo.main(["table", str(run_copy)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and field in err


def test_retrain_refuses_a_config_without_its_recipe_before_training(run_copy, tmp_path, capsys):
    path = run_copy / "config.json"
    for how, field in [("[1]", "expected a JSON object"), (lambda d: d.pop("hyperparams"), "hyperparams"),
                       (lambda d: d.update(hyperparams=[1]), "hyperparams"), (lambda d: d.update(algo="nope"), "algo")]:
        shutil.copy(SOURCE / "config.json", path)
        _corrupt(path, how)
        with pytest.raises((ValueError, TypeError), match=f"{re.escape(str(path))}: .*{field}"):
            zoo.retrain(run_copy, tmp_path / "out")
        assert zoo.main(["retrain", str(run_copy), "--out", str(tmp_path / "out")]) == 2
        assert capsys.readouterr().err.startswith(f"error: {path}: ")
    assert not (tmp_path / "out").exists()
    # a bad hyperparameter of the recipe: train's message, naming the config.json it came from
    shutil.copy(SOURCE / "config.json", path)
    _edit_json(path, lambda d: d["hyperparams"].update(n_steps=0))
    with pytest.raises(ValueError, match=f"{re.escape(str(path))}: hyperparameters: n_steps"):
        zoo.retrain(run_copy, tmp_path / "out2", timesteps=64)
    with pytest.raises(SystemExit) as exc:
        zoo.main(["retrain", str(run_copy), "--timesteps", "0"])
    assert exc.value.code == 2 and "--timesteps" in capsys.readouterr().err


def test_retrain_into_the_zoo_itself_replaces_each_agent(run_copy, tmp_path, capsys):
    """``--out agents/zoo replaces the zoo`` (its help, the Makefile, the README): it was refused
    before training, each folder 'already holds a run', in an error that named the agent's
    config.json as if the recipe were broken. Now a retrain into the folder it reads trains
    beside it and replaces it at the end; into another folder that holds a run it is refused
    before training, naming --out."""
    zoo_dir = tmp_path / "Z"
    assert zoo.main(["retrain", str(run_copy), "--out", str(zoo_dir), "--timesteps", "64"]) == 0
    cfg = json.loads((run_copy / "config.json").read_text())
    assert cfg["timesteps"] == 64 and (run_copy / zoo.RECORD).is_file() and not (run_copy / "checkpoints").exists()
    assert sorted(p.name for p in run_copy.parent.iterdir()) == ["seed0"]        # no scratch folder left
    _edit_json(run_copy / "config.json", lambda d: d["hyperparams"].update(n_steps=0))
    assert zoo.main(["retrain", str(run_copy), "--out", str(zoo_dir), "--timesteps", "64"]) == 2
    assert sorted(p.name for p in run_copy.parent.iterdir()) == ["seed0"]        # nor after a bad recipe
    other = tmp_path / "other" / "PMSMTorque" / "ppo" / "seed0"
    shutil.copytree(SOURCE, other)
    capsys.readouterr()
    assert zoo.main(["retrain", str(run_copy), "--out", str(tmp_path / "other"), "--timesteps", "64"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: out: '{other}' already holds a run")
    assert json.loads((other / "config.json").read_text()) == json.loads((SOURCE / "config.json").read_text())


def test_an_in_place_retrain_goes_on_after_a_stop_and_a_cut_swap_is_restored(run_copy, tmp_path, capsys):
    """A stopped in-place retrain left ``.seed0.retrain`` (which refused every later retrain of
    the agent as 'already holds a run'), and a kill between the swap's two renames left the agent
    only as the hidden ``.seed0.old`` (gone from the zoo's and the leaderboard's ``seed*``). The
    next retrain removes the stopped scratch folder (not one a running retrain holds) and first
    puts a cut swap's agent back."""
    import fcntl

    zoo_dir = tmp_path / "Z"
    scratch = run_copy.with_name(".seed0.retrain")
    scratch.mkdir()
    (scratch / "evaluations.csv").write_text("timesteps\n")
    (scratch / ".lock").write_text("12345")
    with open(scratch / ".lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert zoo.main(["retrain", str(run_copy), "--out", str(zoo_dir), "--timesteps", "64"]) == 2
        assert "another retrain of this agent is training there" in capsys.readouterr().err
    assert zoo.main(["retrain", str(run_copy), "--out", str(zoo_dir), "--timesteps", "64"]) == 0
    assert sorted(p.name for p in run_copy.parent.iterdir()) == ["seed0"]
    before = (run_copy / "config.json").read_text()
    run_copy.rename(run_copy.with_name(".seed0.old"))                # killed between the renames
    assert zoo.folders(zoo_dir) == []
    assert zoo.restore_swaps(zoo_dir) == [run_copy] and (run_copy / "config.json").read_text() == before
    shutil.copytree(run_copy, run_copy.with_name(".seed0.old"))      # killed while the old one was removed
    assert zoo.restore_swaps(zoo_dir) == [] and sorted(p.name for p in run_copy.parent.iterdir()) == ["seed0"]
    run_copy.rename(run_copy.with_name(".seed0.old"))
    capsys.readouterr()
    assert zoo.main(["retrain", str(run_copy), "--out", str(zoo_dir), "--timesteps", "64"]) == 0
    assert f"note: {run_copy} restored" in capsys.readouterr().err
    assert sorted(p.name for p in run_copy.parent.iterdir()) == ["seed0"]


@pytest.mark.parametrize("stop, rc, said", [
    (OSError(28, "No space left on device", "/x/model.zip"), 1, "error: '/x/model.zip': No space left on device; "),
    (KeyboardInterrupt(), 130, "interrupted: "),
])
def test_retrain_a_full_disk_or_ctrl_c_is_an_exit_status_saying_what_to_do(run_copy, tmp_path, capsys, monkeypatch,
                                                                          stop, rc, said):
    """A retrain (hours) that met a full disk was agents.train's OSError traceback, Ctrl-C a
    KeyboardInterrupt traceback. Now exit 1 naming the file, 130, and what is left to remove."""
    import agents.train

    def train(*args, **kwargs):
        raise stop

    monkeypatch.setattr(agents.train, "train", train)
    assert zoo.main(["retrain", str(run_copy), "--out", str(tmp_path / "out")]) == rc
    err = capsys.readouterr().err
    assert said in err and "Traceback" not in err
    assert f"a training that did not finish stays in its folder under {tmp_path / 'out'} (remove it" in err


def test_retrain_of_a_folder_given_twice_trains_it_once(run_copy, tmp_path, capsys, monkeypatch):
    """retrain F F trained F, then (hours later) refused the second: its folder held the first's run."""
    trained = []
    monkeypatch.setattr(zoo, "retrain", lambda f, out, timesteps=None: trained.append(f) or run_copy)
    assert zoo.main(["retrain", str(run_copy), str(run_copy.parent / "." / "seed0"), "--out", str(tmp_path / "o")]) == 0
    assert trained == [run_copy]


def test_record_writes_its_file_atomically(run_copy, monkeypatch):
    """thesis_step.json was written in place: a kill while writing left a part of it."""
    import os

    real, seen = os.replace, []
    monkeypatch.setattr(os, "replace", lambda src, dst: (seen.append(Path(dst)), real(src, dst)))
    rec = zoo.record(run_copy)
    assert seen == [run_copy / zoo.RECORD] and json.loads((run_copy / zoo.RECORD).read_text()) == rec


@pytest.mark.parametrize("action", ["check", "record", "table"])
@pytest.mark.parametrize("option", [["--out", "elsewhere"], ["--timesteps", "64"]])
def test_retrain_options_with_another_action_are_a_usage_error(run_copy, capsys, action, option):
    """check/record/table --out or --timesteps ran without them, as if they were not given."""
    with pytest.raises(SystemExit) as exc:
        zoo.main([action, str(run_copy), *option])
    assert exc.value.code == 2 and f"{option[0]}: applies to retrain only, not to {action}" in capsys.readouterr().err


def test_check_without_a_record_names_the_folder_once(run_copy, capsys):
    (run_copy / zoo.RECORD).unlink()
    assert zoo.main(["check", str(run_copy)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {run_copy}: no {zoo.RECORD} (python -m agents.zoo record {run_copy})\n"


def test_a_cut_model_is_an_error_naming_it(run_copy, capsys):
    model = run_copy / "best_model.zip"
    model.write_bytes(model.read_bytes()[:70000])
    (run_copy / "best_model_export.npz").unlink()
    with pytest.raises(ValueError, match=f"{re.escape(str(run_copy / 'best_model.zip'))}: cannot load it as a ppo model"):
        zoo.check(run_copy)
    assert zoo.main(["check", str(run_copy)]) == 2
    assert "best_model.zip" in capsys.readouterr().err


# --- agents.sweep: every trial checked in the driver, before Ray -------------------------------------

from agents import sweep as sw  # noqa: E402

SWEEP = ["--env", "PMSMTorque", "--algo", "ppo", "--seed", "0", "--address", "local"]
BAD_SWEEP = [
    (["--timesteps", "-5"], "timesteps"),
    (["--n-envs", "0"], "n_envs"),
    (["--eval-freq", "-5"], "eval_freq"),
    (["--checkpoint-freq", "-1"], "checkpoint_freq"),
    (["--eval-cases", "0"], "eval_cases"),
    (["--eval-freq", "0", "--eval-cases", "4"], "eval_cases: --eval-freq 0 runs no validation"),
    (["--env-kwargs", "bogus=1"], "env_kwargs: the env takes no ['bogus']"),
    (["--env-kwargs", "actuation=bogus"], "actuation"),
    (["--grid", "bogus=[1,2]"], "hyperparameters: ppo takes no ['bogus']"),
    (["--hp", "seed=3"], "hyperparameters: seed: set by agents.train (--seed)"),
    (["--grid", "n_steps=[0,-1]"], "hyperparameters: n_steps"),
    (["--algo", "dqn", "--env-kwargs", "actuation=continuous"], "algo 'dqn' takes Discrete"),
    (["--conf", "/nonexistent.yml"], "no file /nonexistent.yml"),
    (["--seed", "99999999999999999999"], "seed: expected an integer in [0, 4294967295]"),
    (["--seed", "1000000"], "leaderboard test seeds"),
    (["--seed", "999999"], "leaderboard test seeds"),          # its n_envs sub-envs reach 1000000
    (["--seed", "4294967295"], "seed: seed 4294967295 with n_envs"),
    (["--cpus-per-trial", "0"], "threads"),
    (["--grid", "n_steps=[64,128]", "n_steps=[32,64]"], "--grid: n_steps given twice ('n_steps=[32,64]')"),
    (["--hp", "gamma=0.9", "gamma=0.8"], "--hp: gamma given twice"),
    # both trained into one folder; the message blamed the grid
    (["--env", "PMSMTorque", "PMSMTorque-v0"], "envs: expected distinct ones, got ['PMSMTorque', 'PMSMTorque-v0']"),
    (["--algo", "ppo", "PPO"], "algos: expected distinct ones, got ['ppo', 'PPO'] (as ['ppo', 'ppo'])"),
]


@pytest.fixture
def no_ray(monkeypatch):
    """Fail the test if the sweep gets as far as Ray."""
    from benchmarks import ray_backend

    def refuse(*args, **kwargs):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(ray_backend, "map_unordered", refuse)
    monkeypatch.setattr(ray_backend, "session", refuse)


@pytest.mark.parametrize("args, message", BAD_SWEEP, ids=[" ".join(a) for a, _ in BAD_SWEEP])
def test_a_bad_trial_argument_is_a_usage_error_before_ray(no_ray, tmp_path, capsys, args, message):
    out = tmp_path / "sweep"
    base = [a for a in SWEEP]
    for flag in ("--env", "--algo", "--seed"):       # the case's own value replaces the default one
        if flag in args:
            i = base.index(flag)
            del base[i:i + 2]
    assert sw.main(base + args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err, err
    assert not out.exists()


def test_a_file_in_the_place_of_a_trials_folder_is_a_usage_error_before_ray(no_ray, tmp_path, capsys):
    """The trained run could not land there (a rename over a file), after its training on Ray."""
    out = tmp_path / "sweep"
    (out / "PMSMTorque" / "ppo").mkdir(parents=True)
    (out / "PMSMTorque" / "ppo" / "seed0").write_text("")
    assert sw.main(SWEEP + ["--out", str(out)]) == 2
    assert f"out: cannot make the output folder '{out / 'PMSMTorque' / 'ppo' / 'seed0'}': it is a file" in \
        capsys.readouterr().err


def test_a_file_above_the_trials_folders_is_a_usage_error_also_when_listing(no_ray, tmp_path, capsys):
    """``--list --out /etc/passwd`` listed trial folders below a file ('to run'), and
    ``checks.folder_place`` passed a folder below a file, which no run could be made in."""
    (tmp_path / "file").write_text("")
    for extra in ([], ["--list"]):
        assert sw.main(SWEEP + ["--out", str(tmp_path / "file"), *extra]) == 2
        assert f"out: cannot make the output folder '{tmp_path / 'file' / 'PMSMTorque' / 'ppo' / 'seed0'}': " \
               f"'{tmp_path / 'file'}' above it is a file" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_max_retries_is_checked(no_ray, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        sw.main(SWEEP + ["--out", str(tmp_path / "s"), "--max-retries", "-3"])
    assert exc.value.code == 2 and "--max-retries: expected an integer in [0, 100], got -3" in capsys.readouterr().err
    found = sw.trials(["PMSMTorque"], ["ppo"], [0], tmp_path / "s")
    with pytest.raises(ValueError, match="max_retries"):
        sw.sweep(found, tmp_path / "s", max_retries=-3)
    assert not (tmp_path / "s").exists()


def test_sweep_checks_trials_made_by_hand(no_ray, tmp_path):
    good = sw.trials(["PMSMTorque"], ["ppo"], [0], tmp_path / "s")[0]
    import dataclasses

    for change, match in ((dict(timesteps=0), "timesteps"), (dict(eval_bounds="nope"), "eval_bounds"),
                          (dict(hp={"gamma": 2}), "gamma"), (dict(seed=1_000_000), "test seeds")):
        with pytest.raises((ValueError, TypeError), match=match):
            sw.sweep([dataclasses.replace(good, **change)], tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_describe_failure_strips_colours_and_tells_a_bad_argument_from_a_crash():
    ray = pytest.importorskip("ray")
    err = ray.exceptions.RayTaskError("run_trial", "\x1b[36mray::run_trial()\x1b[39m\nTraceback ...",
                                      ValueError("hyperparameters: n_steps: expected a positive integer, got 0"))
    assert sw.describe_failure(err) == ("ValueError: hyperparameters: n_steps: expected a positive integer, got 0",
                                        False)
    text, again = sw.describe_failure(ray.exceptions.WorkerCrashedError())
    assert again and "\x1b" not in text and text.startswith("WorkerCrashedError")
    text, again = sw.describe_failure(ray.exceptions.RayTaskError("run_trial", "tb", RuntimeError("\x1b[31mboom\x1b[0m")))
    assert (text, again) == ("RuntimeError: boom", True)


def test_clear_stale_scratch_keeps_live_owners_only(tmp_path, monkeypatch):
    from benchmarks import ray_backend
    import os
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    root = tmp_path / "qtoc-sweep"
    for name in ("live", "dead", "unowned"):
        (root / name).mkdir(parents=True)
        (root / name / "model.zip").write_bytes(b"x")
    (root / "live.owner").write_text(f"{os.getpid()} {ray_backend._start_time(os.getpid())}\n")
    (root / "dead.owner").write_text("999999999 12345\n")                 # beyond any pid_max
    (root / "orphan.owner").write_text("999999999 1\n")
    (root / "reused.owner").write_text(f"{os.getpid()} 1\n")              # this pid, another start time
    removed = sw.clear_stale_scratch()
    assert sorted(p.name for p in removed) == ["dead", "unowned"]
    assert sorted(p.name for p in root.iterdir()) == ["live", "live.owner"]
