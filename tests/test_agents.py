"""agents: training toolchain, run folders (both layouts), benchmark loading, bad input.

Each run trains for a few thousand steps at most: these check the plumbing (save, load, frozen
normalisation, evaluation with the benchmark's metrics), not learning; the trained agents and
their figures are in the README.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from agents.algos import ALGOS, get_algo  # noqa: E402
from agents.config import parse_overrides, read_entry, training_config  # noqa: E402
from agents.evaluate import evaluate, main as evaluate_main  # noqa: E402
from agents.run_folder import CONFIG_KEYS, EVALUATION_COLUMNS, RunPolicy, load_run  # noqa: E402
from agents.train import main as train_main, train  # noqa: E402
from benchmarks.episode import run_case  # noqa: E402
from benchmarks.scenarios import cases  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TORQUE = "qtoc/PMSMTorque-v0"
SMALL_NET = {"policy_kwargs": "dict(net_arch=[16])"}
# per algorithm: env kwargs and hyperparameters for a run of a few thousand steps
SMOKE = {
    "ppo": ({"actuation": "continuous"}, {"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1}),
    "a2c": ({"actuation": "finite"}, {"n_envs": 4, "n_steps": 8}),
    "sac": ({"actuation": "continuous"}, {"learning_starts": 200, "batch_size": 32, "train_freq": 8}),
    "td3": ({"actuation": "continuous"}, {"learning_starts": 200, "batch_size": 32, "train_freq": 8}),
    "dqn": ({"actuation": "finite"}, {"learning_starts": 200, "batch_size": 32, "train_freq": 8}),
    "tqc": ({"actuation": "continuous"}, {"learning_starts": 200, "batch_size": 32, "train_freq": 8}),
    "ppo_lstm": ({"actuation": "continuous"}, {"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1,
                                               "policy_kwargs": "dict(net_arch=[16], lstm_hidden_size=16)"}),
}


def _train(tmp_path: Path, algo: str, timesteps: int = 1024, **kw) -> Path:
    env_kwargs, hp = SMOKE[algo]
    hp = {**SMALL_NET, **hp}
    return train(TORQUE, algo, timesteps=timesteps, env_kwargs=env_kwargs, hp=hp, out=tmp_path / algo,
                 eval_freq=timesteps, eval_cases=1, checkpoint_freq=timesteps, progress_bar=False,
                 tensorboard=False, **kw)


@pytest.mark.parametrize("algo", sorted(SMOKE))
def test_smoke_train_save_load_evaluate(tmp_path, algo):
    out = _train(tmp_path, algo)
    cfg = json.loads((out / "config.json").read_text())
    assert tuple(cfg) == CONFIG_KEYS
    assert cfg["env_id"] == TORQUE and cfg["algo"] == algo and cfg["timesteps"] == 1024
    assert cfg["env_kwargs"] == SMOKE[algo][0]
    assert cfg["cpu_seconds"] > 0 and cfg["wall_seconds"] > 0 and cfg["versions"]["stable_baselines3"]
    assert (out / "model.zip").is_file() and (out / "best_model.zip").is_file()
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    with open(out / "evaluations.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == EVALUATION_COLUMNS and rows[-1]["timesteps"] == "1024"
    run = load_run(out, "final")
    assert run.algo == algo and run.env_id == TORQUE and run.model_path.name == "model.zip"
    assert isinstance(run.model, get_algo(algo).cls())
    env = gym.make(TORQUE, **SMOKE[algo][0])
    policy = RunPolicy(run)
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        action, _ = policy.predict(obs)
        assert env.action_space.contains(np.asarray(action).astype(env.action_space.dtype).reshape(env.action_space.shape))
        obs, *_ = env.step(action)
    rows = evaluate(run)
    assert [r["case"] for r in rows] == [c.name for c in cases("thesis", [TORQUE], [SMOKE[algo][0]["actuation"]])]
    r = rows[0]
    assert r["t_min_band"] > 0 and isinstance(r["settled"], bool) and isinstance(r["admissible"], bool)
    assert math.isnan(r["ratio"]) != r["settled"]          # a ratio exactly when it settles


def test_vecnormalize_round_trip_through_the_benchmark(tmp_path):
    from benchmarks.episode import run_policy

    env_kwargs, hp = SMOKE["ppo"]
    out = train(TORQUE, "ppo", timesteps=2048, env_kwargs=env_kwargs, hp={**SMALL_NET, **hp}, out=tmp_path / "n",
                eval_freq=0, checkpoint_freq=0, progress_bar=False, tensorboard=False)
    assert json.loads((out / "config.json").read_text())["normalize"]["norm_obs"] is True  # ppo.yml's entry
    run = load_run(out)
    vn = run.vecnormalize
    assert vn is not None and not vn.training and not vn.norm_reward
    assert np.all(vn.obs_rms.var > 0) and not np.allclose(vn.obs_rms.mean, 0.0)
    case = cases("thesis", [TORQUE], ["continuous"])[0]
    row = run_case(case, str(out))
    assert row["status"] == "ok", row.get("error")

    class Hand:
        """The model on the saved statistics, driven by hand."""

        def predict(self, o, deterministic=True):
            return run.model.predict(vn.normalize_obs(o), deterministic=True)[0], None

    hand = run_policy(case, Hand())       # the benchmark's row is this episode (the copper energy
    assert hand["steps"] == row["steps"] and hand["copper_j"] == row["copper_j"]   # sums the trajectory)
    raw = run_policy(case, run.model)     # the same model on raw observations acts otherwise
    assert raw["copper_j"] != row["copper_j"]
    # a normalised run without its statistics is refused, not run on raw observations
    (out / "vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="vecnormalize.pkl"):
        load_run(out)


def test_rl_zoo3_command_runs_the_same_configuration(tmp_path):
    # rl_zoo3 is not imported here: its import patches gymnasium's TimeLimit (rl_zoo3.gym_patches)
    # for every later test of this process
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl-zoo3 is not installed (the zoo extra)")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--gym-packages", "qtoc_envs", "--env", TORQUE, "--algo", "ppo",
           "-conf", str(ROOT / "agents/hyperparams/ppo.yml"), "-n", "2048", "--eval-freq", "-1", "-f",
           str(tmp_path / "logs"), "--seed", "1", "--hyperparams", "n_steps:32", "n_epochs:1"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    folder = tmp_path / "logs" / "ppo" / "qtoc-PMSMTorque-v0_1"
    run = load_run(folder)
    assert run.layout == "rl-zoo3" and run.algo == "ppo" and run.env_id == TORQUE
    entry, _ = read_entry("ppo", TORQUE)
    tc = training_config(entry)
    assert run.env_kwargs == tc.env_kwargs                         # the YAML entry's env kwargs
    assert run.vecnormalize is not None and not run.vecnormalize.training   # and its normalize
    assert run.config["hyperparams"]["n_envs"] == tc.n_envs
    assert run.model.n_steps == 32 and run.model.batch_size == entry["batch_size"]
    rows = evaluate(run)
    assert rows[0]["case"] == "step" and rows[0]["t_min_band"] > 0
    row = run_case(cases("thesis", [TORQUE], ["continuous"])[0], str(folder))
    assert row["status"] == "ok", row.get("error")


def test_yaml_entries_parse_for_every_algorithm():
    for name, algo in ALGOS.items():
        entry, key = read_entry(name, "qtoc/NoSuch-v0")
        assert key == "default"
        tc = training_config(entry, action_dim=2)
        space = gym.spaces.Box(-1, 1, (2,)) if tc.env_kwargs["actuation"] == "continuous" else gym.spaces.Discrete(8)
        assert algo.takes(space), name
    assert parse_overrides(["gamma=0.9", "net=[1, 2]"]) == {"gamma": 0.9, "net": [1, 2]}
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["oops"])


def test_a_key_named_twice_in_yaml_is_an_error_not_the_last_value(tmp_path):
    """PyYAML keeps the last of a repeated key without a word: an entry of a hyperparameter file
    with n_steps twice, or the file with an env's entry twice, trained on whichever came last."""
    conf = tmp_path / "ppo.yml"
    conf.write_text("qtoc/PMSMTorque-v0:\n  n_steps: 128\n  gamma: 0.99\n  n_steps: 64\n")
    with pytest.raises(ValueError, match=re.escape(f"hyperparameters: {conf} is not valid YAML: found the key "
                                                   "'n_steps' twice (line 4, column 3)")):
        read_entry("ppo", "qtoc/PMSMTorque-v0", conf)
    conf.write_text("qtoc/PMSMTorque-v0:\n  n_steps: 128\nqtoc/PMSMTorque-v0:\n  n_steps: 64\n")
    with pytest.raises(ValueError, match="found the key 'qtoc/PMSMTorque-v0' twice"):
        read_entry("ppo", "qtoc/PMSMTorque-v0", conf)
    with pytest.raises(ValueError, match="--hp: policy_kwargs: cannot read .* found the key 'net_arch' twice"):
        parse_overrides(["policy_kwargs={net_arch: [8], net_arch: [16]}"], "--hp")
    conf.write_text("base: &b\n  gamma: 0.9\nqtoc/PMSMTorque-v0:\n  <<: *b\n  gamma: 0.95\n")   # a merge is no repeat
    assert read_entry("ppo", "qtoc/PMSMTorque-v0", conf)[0] == {"gamma": 0.95}


# ----------------------------------------------------------------------------- bad input
def test_unknown_algorithm_and_env_are_named_with_the_choices(tmp_path):
    with pytest.raises(ValueError, match=r"algo: unknown 'nope'.*'ppo'.*'tqc'"):
        train(TORQUE, "nope", out=tmp_path)
    with pytest.raises(ValueError, match=r"unknown 'NoSuch'.*PMSMTorque-v0"):
        train("NoSuch", "ppo", out=tmp_path)
    assert train_main(["NoSuch", "--algo", "ppo", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("algo,actuation,space", [("dqn", "continuous", "Box"), ("sac", "finite", "Discrete"),
                                                  ("tqc", "finite", "Discrete")])
def test_an_algorithm_that_cannot_take_the_action_space(tmp_path, algo, actuation, space):
    with pytest.raises(ValueError, match=rf"algo '{algo}' takes .*{space}.*actuation=.*one of the algos"):
        train(TORQUE, algo, env_kwargs={"actuation": actuation}, out=tmp_path, timesteps=10)


def test_an_env_kwarg_the_env_does_not_take(tmp_path):
    with pytest.raises(ValueError, match=r"takes no \['no_such'\].*'actuation'"):
        train(TORQUE, "ppo", env_kwargs={"no_such": 1}, out=tmp_path, timesteps=10)


@pytest.mark.parametrize("argv,message", [
    (["--hp", "n_steps=0"], "hyperparameters: n_steps: expected a positive integer, got 0"),
    (["--hp", "batch_size=-1"], "hyperparameters: batch_size: expected a positive integer, got -1"),
    (["--hp", "n_epochs=2.5"], "hyperparameters: n_epochs: expected a positive integer <= 10000, got 2.5"),
    (["--hp", "gamma=1.5"], "hyperparameters: gamma: expected a number in (0, 1], got 1.5"),
    (["--eval-freq", "-5"], "eval_freq: expected an integer in [0, 1000000000], got -5"),
    (["--checkpoint-freq", "-1"], "checkpoint_freq: expected an integer in [0, 1000000000], got -1"),
    (["--out", "{file}/run"], "out: cannot make the output folder"),
])
def test_bad_training_arguments_are_named_before_training(tmp_path, capsys, argv, message):
    """n_steps=0 was SB3's AssertionError traceback, a negative --eval-freq meant no validation
    without a word, and an --out below a file a NotADirectoryError traceback."""
    (tmp_path / "file").write_text("")
    argv = [a.replace("{file}", str(tmp_path / "file")) for a in argv]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "run")]
    assert train_main(["DoubleIntegrator", "--timesteps", "64", "--n-envs", "2", "--no-progress", *out, *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_n_timesteps_may_be_written_1e6():
    """YAML reads 1e6 as the string "1e6" (rl-zoo3's files write it so); it stays a count."""
    assert training_config({"n_timesteps": "1e6"}).n_timesteps == 1_000_000
    with pytest.raises(ValueError, match="n_steps: expected a positive integer, got '1e3'"):
        training_config({"n_timesteps": 10, "n_steps": "1e3"})


def test_a_model_for_another_env_is_refused(tmp_path, capsys):
    out = _train(tmp_path, "dqn", timesteps=300)
    run = load_run(out)
    with pytest.raises(ValueError, match=r"trained on qtoc/PMSMTorque-v0, the case is qtoc/PMSMSpeed-v0"):
        evaluate(run, "PMSMSpeed")
    assert evaluate_main([str(out), "--env", "DoubleIntegrator"]) == 2
    assert "does not fit qtoc/DoubleIntegrator-v0" in capsys.readouterr().err
    from benchmarks.run import run_suite

    with pytest.raises(ValueError, match=r"trained on qtoc/PMSMTorque-v0 with actuation='finite'"):
        run_suite("thesis", envs=["PMSMSpeed"], policy_specs=[str(out)], out=tmp_path / "b", plots=False)
    # on its own env but the other actuation: not applicable (n/a), not an error
    row = run_case(cases("thesis", [TORQUE], ["continuous"])[0], str(out))
    assert row["status"] == "n/a"
    # another plant than the case's: refused by name
    cfg = json.loads((out / "config.json").read_text())
    cfg["env_kwargs"]["v_dc"] = 400.0
    (out / "config.json").write_text(json.dumps(cfg))
    row = run_case(cases("thesis", [TORQUE], ["finite"])[0], str(out))
    assert row["status"] == "error" and "v_dc=400.0 (the case uses 565.0)" in row["error"]


def test_a_folder_that_is_no_run(tmp_path):
    with pytest.raises(ValueError, match="neither an agents.train run folder"):
        load_run(tmp_path)
    with pytest.raises(ValueError, match="no run folder or model file"):
        load_run(tmp_path / "missing")


def test_run_policy_decides_every_decision_interval_samples_and_holds():
    from agents.run_folder import Run

    class Counting:
        calls = 0

        def predict(self, obs, deterministic=True):
            Counting.calls += 1
            return np.array([float(Counting.calls)]), None

        observation_space = gym.spaces.Box(-1.0, 1.0, (6,))

    run = Run(Path("."), "agents", Path("model.zip"), Counting(), None, TORQUE, {"decision_interval": 3}, "ppo")
    policy = RunPolicy(run)
    actions = [float(policy.predict(np.zeros(6, np.float32))[0][0]) for _ in range(7)]
    assert actions == [1, 1, 1, 2, 2, 2, 3]
    policy.reset()
    assert float(policy.predict(np.zeros(6, np.float32))[0][0]) == 4     # a new episode decides at once
    with pytest.raises(ValueError, match="decision_interval"):
        RunPolicy(Run(Path("."), "agents", Path("m.zip"), Counting(), None, TORQUE, {"decision_interval": 0}, "ppo"))


def test_a_decision_interval_run_is_benchmarked_sample_by_sample(tmp_path):
    """A run trained with decision_interval K, reward "time" and episode_end "target": the case's
    env takes none of them (the benchmark records every sample of its fixed-length case), and the
    policy decides every K samples."""
    di = "qtoc/DoubleIntegrator-v0"
    env_kwargs = {"actuation": "continuous", "reward": "time", "episode_end": "target", "decision_interval": 10}
    out = train(di, "ppo", timesteps=512, env_kwargs=env_kwargs, out=tmp_path / "di",
                hp={**SMALL_NET, "n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
                eval_freq=0, checkpoint_freq=0, progress_bar=False, tensorboard=False)
    case = cases("thesis", [di], ["continuous"], max_time=0.01)[0]
    row = run_case(case, str(out))
    assert row["status"] == "ok", row.get("error")
    assert row["steps"] == math.floor(0.01 / row["h"] + 1e-9)  # every sample of the case, no early end
    run = load_run(out)
    policy = RunPolicy(run)
    calls = []
    predict = run.model.predict
    run.model.predict = lambda *a, **k: (calls.append(1), predict(*a, **k))[1]
    for _ in range(25):
        policy.predict(np.zeros(run.observation_space.shape, np.float32))
    assert len(calls) == 3                                      # samples 0, 10, 20


def test_validation_bounds_are_closed_forms_by_default_and_a_bad_mode_is_named():
    from agents.evaluation import VALIDATION_BOUNDS, validation_bounds, validation_cases

    assert VALIDATION_BOUNDS == "analytic"
    di = validation_cases("qtoc/DoubleIntegrator-v0", "continuous", 2)
    b = validation_bounds(di)
    assert all(x["t_min_band"] > 0 for x in b)          # the analytic DI band time
    # the position task has no closed form: no bound, no solver run (a start took > 200 s in the STPM)
    pos = validation_bounds(validation_cases("qtoc/PMSMPosition-v0", "continuous", 1))
    assert pos[0]["t_min_band"] is None
    with pytest.raises(ValueError, match="eval_bounds.*analytic"):
        validation_bounds(di, "exact")


def test_the_best_model_is_chosen_on_settled_and_admissible_cases():
    """A validation whose cases settle by breaking a soft limit beyond its tolerance scores below
    one that settles fewer within it, as the leaderboard ranks them."""
    from agents.evaluation import selection_score, validation_summary

    def row(settled, admissible, ratio, t):
        return {"settled": settled, "admissible": admissible, "ratio": ratio if settled else math.nan,
                "t_target": t if settled else None}

    fast_over = [row(True, False, 1.01, 0.1)] * 3 + [row(False, True, 0, 0)]
    slow_within = [row(True, True, 1.5, 0.2)] * 2 + [row(False, True, 0, 0)] * 2
    assert validation_summary(fast_over)[0] == 0 and validation_summary(slow_within) == (2, 1.5, 200.0)
    assert selection_score(slow_within, True, -5.0) > selection_score(fast_over, True, 0.0)
    assert selection_score(slow_within, False, 0.0) == (2, -200.0, 0.0)
    assert selection_score(fast_over, True, 3.0) == (0, -math.inf, 3.0)


def test_a_finished_episode_within_its_limits_is_admissible():
    """The validation's admissibility reads run_policy's rows (which carry no runner status): a
    clean episode is admissible, one over |x_0| <= x_0^ of an abstract system or tripped is not."""
    from agents.evaluation import episode_admissible
    from benchmarks.episode import run_policy
    import baselines

    (case,) = [c for c in cases("thesis", ["AbstractTwoMass"], ["continuous"])]
    env = gym.make(case.env_id, actuation="continuous")
    row = run_policy(case, baselines.make("sqtoc", env), "full", {})
    assert "status" not in row and row["worst_excess_pct"] == 0.0
    assert episode_admissible(row, case)
    assert not episode_admissible(dict(row, worst_excess_pct=0.5), case)
    assert not episode_admissible(dict(row, tripped="x0"), case)
