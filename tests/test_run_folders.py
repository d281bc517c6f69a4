"""agents run folders: a run is complete only when config.json (written last) vouches for its
files; a folder that holds a run is not trained into again; every file that cannot be read is
an error naming it; the command lines' arguments are bounded and checked before any folder.

One tiny run (a few hundred steps, module-scoped) is copied and damaged by the tests.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from collections import OrderedDict
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

from agents.evaluate import evaluate, main as evaluate_main  # noqa: E402
from agents.run_folder import (CONFIG_KEYS, RunPolicy, check_finished, finish_run, finished,  # noqa: E402
                               is_run_folder, load_run, read_run_config, write_atomic)
from agents.train import main as train_main, train  # noqa: E402
from qtoc_envs import files  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TORQUE = "qtoc/PMSMTorque-v0"
HP = {"n_steps": 256, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}
TINY = ["PMSMTorque", "--timesteps", "256", "--n-envs", "2", "--no-progress", "--eval-freq", "0",
        "--checkpoint-freq", "0", "--hp", "n_steps=128", "n_epochs=1", "policy_kwargs=dict(net_arch=[8])"]


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """300 timesteps requested: PPO trains whole rollouts of 2 × 256, so 512."""
    return train(TORQUE, "ppo", timesteps=300, n_envs=2, hp=HP, env_kwargs={"actuation": "continuous"},
                 out=tmp_path_factory.mktemp("good") / "run", eval_freq=300, eval_cases=1, checkpoint_freq=0,
                 progress_bar=False, tensorboard=False)


@pytest.fixture
def run(good, tmp_path) -> Path:
    """A copy of the good run to damage."""
    return Path(shutil.copytree(good, tmp_path / "run"))


def _config(folder: Path) -> dict:
    return json.loads((folder / "config.json").read_text())


def _legacy(folder: Path) -> Path:
    """The folder as runs were written before config.json's ``files`` (the zoo's)."""
    cfg = _config(folder)
    cfg.pop("files")
    (folder / "config.json").write_text(json.dumps(cfg))
    return folder


# ----------------------------------------------------------------------------- the completion marker
def test_config_json_records_the_timesteps_trained_and_vouches_for_the_files(good, capsys):
    cfg = _config(good)
    assert tuple(cfg) == CONFIG_KEYS
    assert cfg["timesteps"] == 300 and cfg["timesteps_trained"] == 512
    assert set(cfg["files"]) == {"model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl",
                                 "evaluations.csv"}
    assert not [p for p in good.iterdir() if p.name.endswith(".tmp")]
    r = load_run(good)
    assert r.model_path.name == "best_model.zip" and r.vecnormalize_path.name == "best_vecnormalize.pkl"


def test_unsettled_validation_cases_are_empty_cells_the_readers_take_as_nan(good):
    from benchmarks.learning_curves import read_evaluations

    with open(good / "evaluations.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows and all("nan" not in v.lower() for r in rows for v in r.values())
    for r in rows:
        assert (r["t_target"] == "") == (r["settled"] == "0")
    ev = read_evaluations(good / "evaluations.csv")
    for per in ev.values():
        for c in per.values():
            assert c["settled"] or math.isnan(c["t_target"])


@pytest.mark.parametrize("leftover", ["config.json", "model.zip", "best_model.zip", "evaluations.csv",
                                      "checkpoints", ".model.zip.{pid}@{host}.tmp"])
def test_a_folder_holding_any_run_file_is_not_trained_into(tmp_path, capsys, leftover):
    """A rerun into an existing run folder trained next to the old files: its config.json said
    [8] and 512 steps while best_model.zip, evaluations.csv and checkpoints/ were the old run's.
    (A temporary file of a process that runs, here this one, counts; a dead writer's does not:
    tests/test_output_folders.py.)"""
    leftover = leftover.format(pid=os.getpid(), host=files.host())
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / leftover).mkdir() if leftover == "checkpoints" else (folder / leftover).write_text("old")
    assert train_main([*TINY, "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert f"out: {str(folder)!r} already holds a run ({leftover})" in err and "remove" in err
    assert sorted(p.name for p in folder.iterdir()) == [leftover]
    with pytest.raises(ValueError, match="already holds a run"):
        train(TORQUE, out=folder, timesteps=256, n_envs=2, hp=HP, eval_freq=0, progress_bar=False,
              tensorboard=False)


def test_every_seeds_folder_is_checked_before_the_first_trains(tmp_path, capsys):
    (tmp_path / "seed2").mkdir()
    (tmp_path / "seed2" / "model.zip").write_text("old")
    assert train_main([*TINY, "--seed", "1", "2", "--out", str(tmp_path)]) == 2
    assert "seed2' already holds a run (model.zip)" in capsys.readouterr().err
    assert not (tmp_path / "seed1").exists()


def test_a_folder_without_config_json_did_not_finish(run, capsys):
    (run / "config.json").unlink()
    assert is_run_folder(run)
    with pytest.raises(ValueError, match=r"training did not finish: it holds best_model.zip.*no config.json"):
        load_run(run)
    assert evaluate_main([str(run)]) == 2
    assert "training did not finish" in capsys.readouterr().err


def test_a_finished_run_is_its_config_json_and_the_model_it_lists(good, run, tmp_path):
    """check_finished: the one test of a finished run (agents.sweep skips such folders, load_run
    reads only them)."""
    assert finished(good) and check_finished(good) == read_run_config(good / "config.json")
    assert finished(_legacy(Path(shutil.copytree(good, tmp_path / "legacy"))))    # no files: not checked
    assert not finished(tmp_path / "nothing")
    with pytest.raises(ValueError, match="training did not finish: it has no config.json"):
        check_finished(tmp_path)
    cfg = _config(run)
    del cfg["files"]["model.zip"]
    (run / "config.json").write_text(json.dumps(cfg))
    assert not finished(run)
    with pytest.raises(ValueError, match=r"model.zip: not written by the run"):
        load_run(run, "best")
    (run / "model.zip").unlink()
    assert not finished(run)
    with pytest.raises(ValueError, match=rf"{run / 'model.zip'}: missing; agents.train writes it before"):
        load_run(run, "best")


def test_a_killed_run_is_refused_not_read_as_good(tmp_path):
    """SIGKILL while training, after the first best model was saved: no config.json, so refused."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "agents.train", "PMSMTorque", "--timesteps", "400000", "--n-envs", "2",
           "--hp", "n_steps=64", "n_epochs=1", "policy_kwargs=dict(net_arch=[8])", "--eval-freq", "128",
           "--eval-cases", "1", "--checkpoint-freq", "0", "--no-progress", "--no-tensorboard", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (out / "best_model.zip").is_file() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert (out / "best_model.zip").is_file(), "no best model within 120 s"
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    assert not (out / "config.json").exists()
    with pytest.raises(ValueError, match="training did not finish"):
        load_run(out)


# ----------------------------------------------------------------------------- files the run did not write
def test_a_file_that_is_not_the_one_the_run_wrote_is_refused(run):
    shutil.copyfile(run / "model.zip", run / "best_model.zip")       # a best model from elsewhere
    with pytest.raises(ValueError, match=r"best_model.zip: not the file the run wrote"):
        load_run(run)


def test_a_run_file_config_json_does_not_list_is_refused(run):
    cfg = _config(run)
    del cfg["files"]["best_model.zip"], cfg["files"]["best_vecnormalize.pkl"]   # a run without evaluation
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=r"best_model.zip: not written by the run"):
        load_run(run)
    assert load_run(run, "final").model_path.name == "model.zip"


@pytest.mark.parametrize("legacy", [False, True])
def test_a_missing_best_vecnormalize_is_refused_not_replaced_by_the_final_statistics(run, legacy):
    if legacy:
        _legacy(run)
    (run / "best_vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="best_vecnormalize.pkl"):
        load_run(run)
    assert load_run(run, "final").vecnormalize_path.name == "vecnormalize.pkl"


# ----------------------------------------------------------------------------- unreadable files
def _cut(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


DAMAGE = {"truncated": _cut, "empty": lambda p: p.write_bytes(b""), "garbage": lambda p: p.write_bytes(b"\x80\x04junk" * 50)}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
@pytest.mark.parametrize("name,which", [("model.zip", "final"), ("best_model.zip", "best")])
def test_a_damaged_model_is_an_error_naming_it(run, damage, name, which):
    DAMAGE[damage](run / name)
    with pytest.raises(ValueError, match=rf"{name}: not the file the run wrote"):
        load_run(run, which)
    _legacy(run)                              # without the hashes, the loader's own error
    with pytest.raises(ValueError, match=rf"{name}: cannot load it as a ppo model"):
        load_run(run, which)


@pytest.mark.parametrize("damage", sorted(DAMAGE) + ["another object"])
def test_damaged_statistics_are_an_error_naming_them(run, damage):
    _legacy(run)
    path = run / "vecnormalize.pkl"
    if damage == "another object":
        path.write_bytes(pickle.dumps({"obs_rms": None}))
        match = "expected pickled VecNormalize statistics, got a dict"
    else:
        DAMAGE[damage](path)
        match = "cannot read it as VecNormalize statistics"
    with pytest.raises(ValueError, match=rf"vecnormalize.pkl: {match}"):
        load_run(run, "final")


@pytest.mark.parametrize("text,expected", [
    ("", "not valid JSON"),
    ('{"env_id": "qtoc/PMSM', "not valid JSON"),
    ("null", "expected a JSON object"),
    ("[1]", "expected a JSON object"),
])
def test_an_unreadable_config_json_is_an_error_naming_it(run, text, expected):
    (run / "config.json").write_text(text)
    with pytest.raises(ValueError, match=expected) as exc:
        load_run(run)
    assert str(run / "config.json") in str(exc.value)


@pytest.mark.parametrize("field,value,expected", [
    ("env_kwargs", [1], "env_kwargs: expected a dict"),
    ("env_kwargs", "abc", "env_kwargs: expected a dict"),
    ("env_kwargs", {"nope": 1}, r"env_kwargs: the env takes no \['nope'\]"),
    ("env_id", 5, "env_id: expected a registered env id"),
    ("env_id", "qtoc/Nope-v0", "env_id: expected a registered env id, one of .*got 'qtoc/Nope-v0'"),
    ("algo", "nope", "algo: unknown 'nope'"),
    ("algo", None, "algo: expected a name"),
    ("algo", "sac", "best_model.zip: cannot load it as a sac model"),
    ("normalize", "yes", "normalize: expected false or the VecNormalize kwargs"),
    ("files", "all", r"files: expected \{file name: SHA-256\}"),
])
def test_a_bad_config_field_is_an_error_naming_the_file_and_field(run, field, value, expected):
    cfg = _config(run)
    cfg[field] = value
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=expected) as exc:
        load_run(run)
    assert str(run) in str(exc.value)


def test_writes_are_atomic(tmp_path):
    path = tmp_path / "f.bin"
    write_atomic(path, b"old")

    def fails(f):
        f.write(b"part of the new")
        raise TypeError("the writer fails")

    with pytest.raises(TypeError, match="the writer fails"):
        write_atomic(path, fails)                    # the write fails: the old file stays whole
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["f.bin"]
    write_atomic(path, lambda f: f.write(b"new"))
    assert path.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["f.bin"]
    with pytest.raises(ValueError, match=r"config.json: Out of range float.*NaN or an infinity"):
        finish_run(tmp_path, {"x": math.nan})
    assert not (tmp_path / "config.json").exists()


# ----------------------------------------------------------------------------- command lines
@pytest.mark.parametrize("argv,message", [
    (["--timesteps", str(10 ** 30)], "timesteps: expected an integer in [1, 1000000000]"),
    (["--n-envs", "100000"], "n_envs: expected an integer in [1, 1024]"),
    (["--threads", "100000"], "threads: expected an integer in [1, 256]"),
    (["--hp", "n_steps=10000000000"], "hyperparameters: n_steps: a rollout of n_envs × n_steps = 2 × 10000000000"),
    (["--algo", "sac", "--env-kwargs", "actuation=continuous", "--hp", "buffer_size=1000000000000"],
     "hyperparameters: buffer_size: expected a positive integer <= 10000000"),
    (["--hp", "target_kl=.nan"], "hyperparameters: target_kl: expected a finite number, got nan"),
    (["--hp", "max_grad_norm=.inf"], "hyperparameters: max_grad_norm: expected a finite number, got inf"),
    (["--hp", "policy_kwargs={net_arch: [8], x: [.nan]}"], "hyperparameters: policy_kwargs: x[0]: expected a finite"),
    (["--hp", "bogus=1"], "hyperparameters: ppo takes no ['bogus']"),
    (["--hp", "env_kwargs=5"], "hyperparameters: env_kwargs: expected a mapping of env arguments, got int"),
    (["--hp", "policy=MlpLstmPolicy"], "policy"),
    (["--seed", "1000000"], "seed: training/validation seeds [1000000"),
    (["--seed", "999999"], "seed: training/validation seeds [1000000"),
    (["--seed", "-1"], "seed: expected an integer in [0, 4294967295], got -1"),
    (["--seed", "4294967296"], "seed: expected an integer in [0, 4294967295], got 4294967296"),
    (["--seed", "1", "1"], "seed: expected different seeds, got [1, 1]"),
    (["--eval-cases", "0"], "eval_cases: expected an integer in [1, 10000], got 0"),
    # the second value replaced the first without a word; a bad item did not name its option
    (["--hp", "gamma=0.9", "gamma=0.8"], "--hp: gamma given twice ('gamma=0.8'); give each key once"),
    (["--env-kwargs", "v_dc=400", "v_dc=500"], "--env-kwargs: v_dc given twice ('v_dc=500')"),
    (["--env-kwargs", "oops"], "--env-kwargs: expected key=value, got 'oops'"),
    # validation settings without a validation were accepted and changed nothing
    (["--eval-freq", "0", "--eval-cases", "5"], "eval_cases: --eval-freq 0 runs no validation, so --eval-cases"),
    (["--eval-freq", "0", "--eval-bounds", "lp"], "eval_bounds: --eval-freq 0 runs no validation"),
])
def test_bad_arguments_are_usage_errors_before_any_folder(tmp_path, capsys, argv, message):
    assert train_main(["PMSMTorque", "--timesteps", "256", "--n-envs", "2", "--no-progress",
                       "--out", str(tmp_path / "run"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("verbose", ["-1", "7"])
def test_an_sb3_verbosity_sb3_does_not_have_is_a_usage_error(tmp_path, capsys, verbose):
    """--verbose -1 or 7 trained (SB3 takes any int, printing as 0 or 2)."""
    with pytest.raises(SystemExit) as e:
        train_main([*TINY, "--verbose", verbose, "--out", str(tmp_path / "run")])
    assert e.value.code == 2 and "--verbose: invalid choice" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_file_in_the_place_of_a_later_seeds_folder_is_refused_before_the_first_trains(tmp_path, capsys):
    """--seed 0 1 with a file at <out>/seed1 trained seed 0 and then failed on seed 1."""
    (tmp_path / "seed1").write_text("")
    assert train_main([*TINY, "--seed", "0", "1", "--out", str(tmp_path)]) == 2
    assert f"out: cannot make the output folder '{tmp_path / 'seed1'}': it is a file" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["seed1"]


def test_an_empty_out_and_a_missing_tensorboard_are_usage_errors(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert train_main(["PMSMTorque", "--out", ""]) == 2
    assert "out: expected a folder path, got ''" in capsys.readouterr().err
    assert train_main(["PMSMTorque", "--seed", "-1"]) == 2          # the default folder is not made either
    assert list(tmp_path.iterdir()) == []
    if importlib.util.find_spec("tensorboard") is None:
        assert train_main([*TINY, "--tensorboard", "--out", str(tmp_path / "tb")]) == 2
        assert "tensorboard: requested, but the tensorboard package is not installed" in capsys.readouterr().err
        assert not (tmp_path / "tb").exists()


def test_timesteps_beyond_the_request_are_recorded_with_a_note(tmp_path, capsys):
    assert train_main([*TINY, "--timesteps", "100", "--out", str(tmp_path / "r")]) == 0
    cfg = _config(tmp_path / "r")
    assert cfg["timesteps"] == 100 and cfg["timesteps_trained"] == 256
    assert "trained 256 timesteps for the 100 requested" in capsys.readouterr().err


def test_evaluate_random_is_bounded_before_the_run_is_loaded(tmp_path, capsys):
    assert evaluate_main([str(tmp_path / "none"), "--random", str(10 ** 20)]) == 2
    assert "random: expected an integer in [0, 10000]" in capsys.readouterr().err


def test_evaluate_an_empty_env_is_refused_not_read_as_the_runs(good, capsys):
    """``--env ''`` evaluated on the run's own env, as if --env were not given."""
    assert evaluate_main([str(good), "--env", ""]) == 2
    out, err = capsys.readouterr()
    assert "--env: unknown ''; expected one of" in err and out == ""
    with pytest.raises(ValueError, match="--env: unknown ''"):
        evaluate(load_run(good), "")


def test_evaluate_ctrl_c_is_exit_130_without_a_traceback(good, capsys, monkeypatch):
    """Ctrl-C during the episodes (minutes with --random N) was a KeyboardInterrupt traceback."""
    import agents.evaluate

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(agents.evaluate, "evaluate", interrupted)
    assert evaluate_main([str(good)]) == 130
    out, err = capsys.readouterr()
    assert err == "\ninterrupted\n" and out == ""


def test_evaluate_table_says_never_only_of_a_time(good, capsys, monkeypatch):
    """A validation case without a bound (the position task in closed-form mode) that settled read
    'bound never, ratio never', and a NaN overshoot 'never': now '—' where there is no figure, and
    never only for a t_target (and a ratio against a bound) that did not come."""
    import agents.evaluate

    row = {"case": "seed100000", "t_target": 0.06697, "t_min_band": None, "ratio": math.nan, "overshoot_pct": 3.76,
           "violations": 0, "worst_excess_pct": 0.0, "tripped": None, "admissible": True}
    rows = [row, dict(row, case="step", t_target=math.nan, t_min_band=0.07365, overshoot_pct=math.nan),
            dict(row, case="load_step", t_target=math.nan, t_min_band=0.0)]
    monkeypatch.setattr(agents.evaluate, "evaluate", lambda *a: rows)
    assert evaluate_main([str(good)]) == 0
    out = capsys.readouterr().out
    assert "| seed100000 | 66.97 | — | — | 3.76 | 0 | 0 | — | yes |" in out
    assert "| step | never | 73.65 | never | — | 0 | 0 | — | yes |" in out
    assert "| load_step | never | 0 | — | 3.76 |" in out


def test_a_which_that_contradicts_the_model_file_is_refused(good, capsys):
    assert evaluate_main([str(good / "best_model.zip"), "--which", "final"]) == 2
    assert "which: 'final' is model.zip, but the path names best_model.zip" in capsys.readouterr().err
    with pytest.raises(ValueError, match="which: 'best' is best_model.zip"):
        load_run(good / "model.zip", "best")
    assert load_run(good / "model.zip", "final").model_path.name == "model.zip"
    assert load_run(good / "best_model.zip").model_path.name == "best_model.zip"


def test_run_policy_takes_a_sequence_of_names_not_a_string(good):
    run = load_run(good)
    with pytest.raises(TypeError, match="observation_names: expected a sequence of .* not one str"):
        RunPolicy(run, "abcdef")
    n = run.observation_space.shape[0]
    RunPolicy(run, tuple("abcdefghijklmnop"[:n]))


# ----------------------------------------------------------------------------- rl-zoo3 layout
def _zoo(good: Path, tmp_path: Path, args: object = None) -> tuple[Path, Path]:
    """An rl-zoo3 folder of the good run: logs/ppo/qtoc-PMSMTorque-v0_1/ (args.yml as rl-zoo3
    writes it: yaml.dump of an OrderedDict)."""
    folder = tmp_path / "logs" / "ppo" / "qtoc-PMSMTorque-v0_1"
    params = folder / "qtoc-PMSMTorque-v0"
    params.mkdir(parents=True)
    shutil.copyfile(good / "model.zip", folder / "qtoc-PMSMTorque-v0.zip")
    shutil.copyfile(good / "vecnormalize.pkl", params / "vecnormalize.pkl")
    if args is None:
        args = OrderedDict([("algo", "ppo"), ("env", TORQUE), ("env_kwargs", {"actuation": "continuous"}),
                            ("seed", 1), ("gym_packages", ("qtoc_envs",))])
    (params / "args.yml").write_text(args if isinstance(args, str) else yaml.dump(args))
    (params / "config.yml").write_text(yaml.dump(OrderedDict([("n_envs", 2), ("normalize", True)])))
    return folder, params


def test_an_rl_zoo3_folder_is_read_with_a_loader_that_runs_no_code(good, tmp_path):
    folder, params = _zoo(good, tmp_path)
    r = load_run(folder, "final")
    assert r.layout == "rl-zoo3" and r.env_id == TORQUE and r.config["n_envs"] == 2 and r.vecnormalize is not None
    (params / "args.yml").write_text("!!python/object/apply:os.getcwd []\n")
    with pytest.raises(ValueError, match=r"args.yml: not readable as rl-zoo3's YAML.*python/object/apply:os.getcwd"):
        load_run(folder, "final")


@pytest.mark.parametrize("args,expected", [
    ("env: [unclosed\n", "args.yml: not readable as rl-zoo3's YAML"),
    ("- 1\n- 2\n", r"args.yml: expected a mapping \(rl-zoo3 writes one\), got a list"),
    ("just a string\n", r"args.yml: expected a mapping \(rl-zoo3 writes one\), got a str"),
    ("env: qtoc/Nope-v0\n", r"args.yml: env: expected a registered env id, one of \[.*got 'qtoc/Nope-v0'"),
    ("env_kwargs: 5\n", "args.yml: env_kwargs: expected a dict"),
    ("algo: nope\n", "args.yml: algo: unknown 'nope'"),
])
def test_a_broken_rl_zoo3_file_is_an_error_naming_it(good, tmp_path, args, expected):
    folder, _ = _zoo(good, tmp_path, args)
    with pytest.raises(ValueError, match=expected):
        load_run(folder, "final")


def test_an_rl_zoo3_args_yml_without_env_falls_back_to_the_folder_name(good, tmp_path):
    folder, params = _zoo(good, tmp_path, "algo: ppo\nenv_kwargs: {actuation: continuous}\n")
    assert load_run(folder, "final").env_id == TORQUE
    (params / "config.yml").write_text("n_envs: [\n")
    with pytest.raises(ValueError, match="config.yml: not readable"):
        load_run(folder, "final")


def test_a_bare_sb3_zip_is_a_model_and_an_unfinished_run_folder_is_refused(tmp_path):
    """A model SB3's save wrote alone in its folder is an SB3 policy spec (benchmarks.policies
    'sb3'); a folder with run files beside it but no config.json is an unfinished run."""
    from agents.run_folder import is_run_folder, load_run
    from benchmarks.policies import kind

    bare = tmp_path / "bare" / "model.zip"
    bare.parent.mkdir()
    bare.write_bytes(b"PK")
    assert not is_run_folder(bare) and kind(str(bare)) == "sb3"
    (bare.parent / "best_model.zip").write_bytes(b"PK")
    assert is_run_folder(bare) and kind(str(bare)) == "run"
    with pytest.raises(ValueError, match="training did not finish"):
        load_run(bare)
