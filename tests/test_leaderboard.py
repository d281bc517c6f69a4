"""benchmarks.leaderboard and benchmarks.learning_curves on a small zoo made here.

The zoo's agents are SB3 PPO models with their initial weights (what matters here is the
machinery: discovery, the exported decision beside SB3's, the seeds, the tables, resuming),
saved in ``agents.train``'s run-folder layout with a ``VecNormalize`` and an
``evaluations.csv``.
"""
from __future__ import annotations

import csv
import json
import math
import re
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("rliable")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import qtoc_envs  # noqa: E402,F401
from benchmarks import learning_curves as lc  # noqa: E402
from benchmarks import aggregate as ag  # noqa: E402
from benchmarks import leaderboard as lb  # noqa: E402

ENV = "qtoc/PMSMTorque-v0"


def _run_folder(folder, seed: int, actuation: str = "continuous", validation=(100_000, 100_001)) -> None:
    folder.mkdir(parents=True)
    env = gym.make(ENV, actuation=actuation)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu")
    model.save(folder / "model.zip")
    vn = VecNormalize(DummyVecEnv([lambda: gym.make(ENV, actuation=actuation)]), training=False)
    rng = np.random.default_rng(seed)
    n = env.observation_space.shape[0]
    vn.obs_rms.mean, vn.obs_rms.var = rng.normal(0, 0.2, n), rng.uniform(0.5, 2.0, n)
    vn.save(str(folder / "vecnormalize.pkl"))
    (folder / "config.json").write_text(json.dumps({
        "env_id": ENV, "env_kwargs": {"actuation": actuation}, "algo": "ppo", "hyperparams": {}, "seed": seed,
        "n_envs": 4, "timesteps": 2000, "normalize": True}))
    with open(folder / "evaluations.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "case", "t_target", "ratio", "settled"])
        for k, steps in enumerate((1000, 2000)):
            for j, s in enumerate(validation):
                settled = k == 1 or j == 0
                ratio = 1.5 - 0.2 * k + 0.1 * j
                w.writerow([steps, f"seed{s}", 3.5e-4 * ratio if settled else "", ratio if settled else "", settled])


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    root = tmp_path_factory.mktemp("zoo")
    for seed in (0, 1):
        _run_folder(root / "PMSMTorque" / "ppo" / f"seed{seed}", seed)
    return root


@pytest.fixture(scope="module")
def board(zoo, tmp_path_factory):
    out = tmp_path_factory.mktemp("board")
    res = lb.run_leaderboard(zoo, out, envs=["PMSMTorque"], actuations=["continuous", "finite"], n_cases=3,
                             jobs=1, reps=100, command="test")
    return out, res


def test_zoo_discovery_and_seeds(zoo):
    runs = lb.zoo_runs(zoo)
    assert [(r.env_id, r.actuation, r.algo, r.seed) for r in runs] == [(ENV, "continuous", "ppo", 0),
                                                                       (ENV, "continuous", "ppo", 1)]
    assert runs[0].training_seeds == range(0, 4) and runs[0].validation_seeds == {100_000, 100_001}
    assert lb.zoo_runs(zoo, envs=["PMSMSpeed"]) == [] and lb.zoo_runs(zoo, actuations=["finite"]) == []
    lb.check_seeds(runs, 50)


def test_a_run_on_test_seeds_is_refused(tmp_path):
    _run_folder(tmp_path / "PMSMTorque" / "ppo" / "seed0", 0, validation=(lb.TEST_SEED + 2,))
    with pytest.raises(ValueError, match="leaderboard test seeds"):
        lb.check_seeds(lb.zoo_runs(tmp_path), 50)
    lb.check_seeds(lb.zoo_runs(tmp_path), 2)                      # seeds 1_000_000-1_000_001 only


def test_a_misplaced_run_is_refused(tmp_path):
    _run_folder(tmp_path / "PMSMSpeed" / "ppo" / "seed0", 0)
    with pytest.raises(ValueError, match="expected it under"):
        lb.zoo_runs(tmp_path)


def test_leaderboard_rows_tables_and_figures(board, zoo):
    out, res = board
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    policies = {r["policy"] for r in rows}
    exported = {f"export:{zoo}/PMSMTorque/ppo/seed{k}" for k in (0, 1)}
    sb3 = {f"{zoo}/PMSMTorque/ppo/seed{k}" for k in (0, 1)}
    assert exported | sb3 | {"cs_mpc", "foc", "fs_mpc", "fs_mpc_current"} == policies
    random_rows = [r for r in rows if r["suite"] == "random"]
    assert {r["seed"] for r in random_rows} == {str(lb.TEST_SEED + j) for j in range(3)}
    assert not any(r["policy"] in sb3 for r in random_rows)       # SB3 predict on the thesis cases only
    assert all(r["status"] == "ok" for r in rows)
    # the exported decision gives SB3's trajectory, faster
    by = {(r["case"], r["policy"]): r for r in rows if r["suite"] == "thesis"}
    for k in (0, 1):
        a, b = by[("step", f"export:{zoo}/PMSMTorque/ppo/seed{k}")], by[("step", f"{zoo}/PMSMTorque/ppo/seed{k}")]
        assert a["t_target"] == b["t_target"] and a["violations"] == b["violations"]
        assert float(a["decision_us_median"]) < float(b["decision_us_median"])
    assert (zoo / "PMSMTorque" / "ppo" / "seed0" / "model_export.npz").is_file()
    aggs = res["aggregates"]
    fam = [a for a in aggs if a["family"] == f"export:{zoo}/PMSMTorque/ppo" and a["scope"] == "random"]
    assert len(fam) == 1 and fam[0]["runs"] == 2 and fam[0]["cases"] == 3
    text = (out / "leaderboard.md").read_text()
    assert "No trained agents in the zoo for qtoc/PMSMTorque-v0 with finite actuation: thesis controllers only." in text
    assert "Zoo: ppo (2 seeds)." in text and "ppo (zoo)" in text and "cs_mpc (thesis)" in text
    assert "## Summary (3 random cases per env and actuation)" in text
    assert "| PMSMTorque | continuous | " in text and "| PMSMTorque | finite | " in text and "none in the zoo" in text
    assert (out / "aggregate.csv").is_file() and (out / "curves" / "PMSMTorque.png").is_file()


def test_aggregate_of_a_leaderboard_folder_is_the_leaderboards(board, tmp_path, capsys):
    """``python -m benchmarks.aggregate results/leaderboard`` (its docstring's example) was
    "'results/leaderboard/results.json': expected the results file of a benchmark run, found
    nothing": a leaderboard keeps its rows in thesis/ and random/. Now the rows of both are
    aggregated, as the leaderboard does: the same aggregate.csv for the same --reps."""
    out, _ = board
    copy = tmp_path / "board"
    for suite in ("thesis", "random"):
        (copy / suite).mkdir(parents=True)
        shutil.copy(out / suite / "results.json", copy / suite / "results.json")
    assert ag.main([str(copy), "--reps", "100"]) == 0
    assert f"→ {copy / 'aggregate.csv'}" in capsys.readouterr().out
    assert (copy / "aggregate.csv").read_text() == (out / "aggregate.csv").read_text()


def test_aggregate_does_not_replace_a_leaderboards_own_aggregate_csv(board, tmp_path, capsys):
    """``benchmarks.aggregate`` of a whole leaderboard folder wrote its aggregate.csv over the
    leaderboard's (with other --reps or --seed no longer what its leaderboard.md was made from):
    refused; ``--out`` names another file, which gets the same aggregates."""
    out, _ = board
    before = (out / "aggregate.csv").read_text()
    with pytest.raises(SystemExit) as e:
        ag.main([str(out), "--reps", "200"])
    assert e.value.code == 2 and "is the leaderboard's, which leaderboard.md was made from: name another file " \
        "with --out" in capsys.readouterr().err
    assert (out / "aggregate.csv").read_text() == before
    assert ag.main([str(out), "--reps", "100", "--out", str(tmp_path / "again.csv")]) == 0
    assert (tmp_path / "again.csv").read_text() == before


def test_leaderboard_resumes(board, zoo):
    out, _ = board
    before = json.loads((out / "random" / "results.json").read_text())["rows"]
    lb.run_leaderboard(zoo, out, envs=["PMSMTorque"], actuations=["continuous", "finite"], n_cases=3, jobs=1,
                       reps=100, curves=False, command="test")
    after = json.loads((out / "random" / "results.json").read_text())["rows"]
    assert {k: r["finished_at"] for k, r in before.items()} == {k: r["finished_at"] for k, r in after.items()}


def test_no_zoo_runs_the_thesis_controllers(tmp_path):
    res = lb.run_leaderboard(None, tmp_path / "out", envs=["PMSMTorque"], actuations=["finite"],
                             n_cases=2, jobs=1, reps=50, command="test")
    assert res["runs"] == [] and {a["family"] for a in res["aggregates"]} == {"fs_mpc", "fs_mpc_current"}
    assert "thesis controllers only" in (tmp_path / "out" / "leaderboard.md").read_text()


def test_an_env_or_actuation_given_twice_is_ranked_once(tmp_path):
    """--env PMSMTorque PMSMTorque-v0 --actuation finite finite printed the summary row and the
    env's table four times (benchmarks.run runs repeats once; the leaderboard now lists them once)."""
    res = lb.run_leaderboard(None, tmp_path / "out", envs=["PMSMTorque", "PMSMTorque-v0"],
                             actuations=["finite", "finite"], n_cases=2, jobs=1, reps=50, command="test")
    text = (tmp_path / "out" / "leaderboard.md").read_text()
    assert text.count("## PMSMTorque-v0 (finite)") == 1 and text.count("| PMSMTorque | finite | ") == 1
    assert len(res["aggregates"]) == len({(a["family"], a["scope"]) for a in res["aggregates"]})


def test_learning_curve_from_evaluations(zoo):
    ev = lc.read_evaluations(zoo / "PMSMTorque" / "ppo" / "seed0" / "evaluations.csv")
    steps, med, share = lc.curve(ev)
    assert list(steps) == [1000, 2000]
    assert med[0] == np.inf and share[0] == 0.5               # median of (1.5, never); one of two settled
    assert med[1] == pytest.approx(np.median([1.3, 1.4])) and share[1] == 1.0
    assert lc.case_bounds([ev]) == pytest.approx({"seed100000": 3.5e-4, "seed100001": 3.5e-4})


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="cases"):
        lb.run_leaderboard(tmp_path, tmp_path / "o", n_cases=0)
    bad = tmp_path / "e.csv"
    bad.write_text("timesteps,case\n1,seed0\n")
    with pytest.raises(ValueError, match="missing"):
        lc.read_evaluations(bad)


def test_exported_run_follows_its_files(tmp_path):
    """The export beside the model is reused while model and statistics are unchanged, and
    made again when the statistics change; it decides as the run's SB3 model does."""
    from agents.export import export_path, exported_run, load
    from agents.run_folder import RunPolicy, load_run

    folder = tmp_path / "PMSMTorque" / "ppo" / "seed0"
    _run_folder(folder, 0)
    exported_run(load_run(folder))
    sha = load(export_path(folder / "model.zip")).meta["sha256"]
    assert exported_run(load_run(folder)).model.policy.meta["sha256"] == sha
    vn = VecNormalize.load(str(folder / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(ENV,
                                                                                          actuation="continuous")]))
    vn.obs_rms.mean = vn.obs_rms.mean + 0.5
    vn.save(str(folder / "vecnormalize.pkl"))
    run = load_run(folder)
    again = exported_run(run)
    assert again.model.policy.meta["sha256"] != sha and load(export_path(folder / "model.zip")).meta["sha256"] != sha
    remade = load(export_path(folder / "model.zip"))                # version 2: the observation space's bounds
    assert remade.format_version == 2
    np.testing.assert_array_equal(remade.obs_high, run.observation_space.high.astype(np.float64))
    env = gym.make(ENV, actuation="continuous")
    obs, _ = env.reset(seed=3)
    sb3, exp = RunPolicy(run), RunPolicy(again)
    for _ in range(30):
        a, b = sb3.predict(obs)[0], exp.predict(obs)[0]
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-6)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break


def test_a_run_validated_without_bounds_has_no_ratio_curve_but_its_settled_share():
    from benchmarks import learning_curves as lc

    ev = {100: {"seed100000": {"t_target": 0.05, "ratio": math.nan, "settled": True},
                "seed100001": {"t_target": math.nan, "ratio": math.nan, "settled": False}}}
    steps, med, share = lc.curve(ev)
    assert steps.tolist() == [100.0] and math.isnan(med[0]) and share.tolist() == [0.5]
    ev[100]["seed100000"]["ratio"] = 1.2            # bounded: the unsettled case counts as never
    assert lc.curve(ev)[1].tolist() == [math.inf]


def _agg(family, rank, settled, ratio, t, runs=1):
    return {"env": "qtoc/PMSMTorque-v0", "actuation": "continuous", "scope": "random", "family": family,
            "rank": rank, "runs": runs, "settled": settled, "settled_lo": settled - 0.1, "settled_hi": min(settled + 0.05, 1),
            "ratio_median": ratio, "ratio_median_lo": ratio - 0.1, "ratio_median_hi": ratio + 0.1, "t_target_median": t}


def test_summary_pairs_the_best_controller_with_the_best_agent():
    aggs = [_agg("cs_mpc", 1, 1.0, 1.2, 0.5e-3), _agg("foc", 3, 1.0, 2.6, 1.0e-3),
            _agg("export:agents/zoo/PMSMTorque/ppo", 2, 0.92, 1.25, 0.45e-3, runs=3),
            _agg("export:agents/zoo/PMSMTorque/sac", 4, 0.5, math.inf, math.inf, runs=3),
            _agg("agents/zoo/PMSMTorque/ppo", 5, 0.92, 1.25, 0.45e-3, runs=3)]
    text = lb.summary(aggs, [("qtoc/PMSMTorque-v0", "continuous"), ("qtoc/PMSMTorque-v0", "finite")])
    lines = text.splitlines()
    assert len(lines) == 3                     # header, rule, one row (no finite aggregates)
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:6] == ["PMSMTorque", "continuous", "`cs_mpc`", "100 %", "1.200", "0.5"]
    assert cells[6:9] == ["ppo (zoo)", "3", "92 % [82, 97]"]
    assert cells[9] == "1.250 [1.150, 1.350]" and cells[10] == "0.45"
    assert cells[11] == "—" and cells[12] == "yes"          # no rows: no case-by-case quotient
    # an agent family that never settles
    aggs[2]["settled"], aggs[2]["t_target_median"] = 0.5, math.inf
    cells = [c.strip() for c in lb.summary(aggs, [("qtoc/PMSMTorque-v0", "continuous")]).splitlines()[2].strip("|").split("|")]
    assert cells[10] == "never" and cells[11] == "—" and cells[12] == "no"


def _row(policy, case, t, settled=True):
    return {"env": "qtoc/PMSMTorque-v0", "actuation": "continuous", "suite": "random", "case": case, "policy": policy,
            "status": "ok", "settled": settled, "t_target": t if settled else math.inf, "tripped": "",
            "violations": 0, "worst_excess_pct": 0.0, "t_min_band": 1e-4, "ratio": t / 1e-4}


def test_relative_t_target_is_case_by_case():
    fam = "export:agents/zoo/PMSMTorque/ppo"
    rows = [_row("cs_mpc", "c0", 1e-3), _row("cs_mpc", "c1", 2e-3), _row("cs_mpc", "c2", 4e-3, settled=False),
            _row("cs_mpc", "c3", 0.0),
            _row(fam + "/seed0", "c0", 0.5e-3), _row(fam + "/seed0", "c1", 3e-3), _row(fam + "/seed0", "c2", 1e-3),
            _row(fam + "/seed0", "c3", 1e-3),
            _row(fam + "/seed1", "c0", 1e-3, settled=False), _row(fam + "/seed1", "c1", 2e-3)]
    # c2: the controller does not settle; c3: it starts in its band (t_target 0): neither counts
    assert sorted(ag.relative_t_target(rows, fam, "cs_mpc")) == [0.5, 1.0, 1.5, math.inf]
    aggs = [_agg("cs_mpc", 1, 0.75, 1.2, 1.5e-3), _agg(fam, 2, 0.75, 1.25, 1.5e-3, runs=2)]
    cells = [c.strip() for c in lb.summary(aggs, [("qtoc/PMSMTorque-v0", "continuous")], rows).splitlines()[2]
             .strip("|").split("|")]
    assert cells[11] == "1.250"                   # the median of 0.5, 1.0, 1.5, never


# ----------------------------------------------------------------------------- bad zoos and arguments
REPO_RUN = Path(__file__).resolve().parents[1] / "agents" / "zoo" / "PMSMTorque" / "ppo" / "seed0"
FAST = ["--env", "PMSMTorque", "--actuation", "continuous", "--cases", "1", "--max-time", "0.0005", "--no-curves",
        "--reps", "10", "--jobs", "1"]


@pytest.fixture
def zoo_copy(tmp_path):
    """A zoo of one run: a copy of the repository's PMSMTorque ppo seed0 (edit the copy only)."""
    folder = tmp_path / "zoo" / "PMSMTorque" / "ppo" / "seed0"
    shutil.copytree(REPO_RUN, folder)
    return folder


def _leaderboard_error(capsys, zoo, out, *extra) -> str:
    """Run the leaderboard's command line, expect exit status 2 before any case ran; its message."""
    assert lb.main(["--zoo", str(zoo), "--out", str(out), *FAST, *extra]) == 2
    assert not (Path(out) / "thesis").exists()
    return capsys.readouterr().err


def test_a_zoo_that_is_no_folder_or_holds_no_run_is_an_error(tmp_path, capsys, zoo_copy):
    (tmp_path / "afile").write_text("")
    for zoo in (tmp_path / "nozoo_typo", tmp_path / "afile"):
        err = _leaderboard_error(capsys, zoo, tmp_path / "out")
        assert "zoo: expected a folder" in err and str(zoo) in err
    err = _leaderboard_error(capsys, tmp_path / "zoo", tmp_path / "out", "--env", "PMSMSpeed")
    assert "holds no run folder" in err and "PMSMSpeed" in err
    err = _leaderboard_error(capsys, zoo_copy, tmp_path / "out")         # a run folder, not a zoo
    assert "holds no run folder <Env>/<algo>/seed<k>/" in err
    with pytest.raises(SystemExit) as exc:
        lb.main(["--zoo", str(tmp_path / "zoo"), "--no-zoo", "--out", str(tmp_path / "out")])
    assert exc.value.code == 2


def _edit_config(folder, edit) -> None:
    path = folder / "config.json"
    cfg = json.loads(path.read_text())
    cfg = edit(cfg) or cfg
    path.write_text(json.dumps(cfg))


@pytest.mark.parametrize("edit, expected", [
    (lambda c: [c], "config.json: expected a JSON object"),
    (lambda c: c.pop("env_id") and None, r"config.json: missing \['env_id'\]"),
    (lambda c: c.update(env_id=5), "config.json: env_id: expected a registered env id"),
    (lambda c: c.update(env_kwargs="continuous"), "config.json: env_kwargs: expected a dict"),
    (lambda c: c.update(env_kwargs={"actuation": "foo"}), "config.json: env_kwargs.actuation: expected one of"),
    (lambda c: c.update(env_kwargs={"actuaton": "finite"}), "config.json: env_kwargs: the env takes no"),
    (lambda c: c.update(algo=None), "config.json: algo: expected a name"),
    (lambda c: c.update(seed="abc"), "config.json: seed: expected an integer"),
    (lambda c: c.update(seed=-1), "config.json: seed: expected an integer"),
    (lambda c: c.update(seed=1_000_000, n_envs=-5), r"config.json: n_envs: expected an integer in \[1, "),
    (lambda c: c.pop("n_envs") and None, r"config.json: missing \['n_envs'\]"),
])
def test_a_broken_config_is_an_error_naming_the_file_and_the_field(zoo_copy, edit, expected, tmp_path, capsys):
    _edit_config(zoo_copy, edit)
    with pytest.raises(ValueError, match=expected) as exc:
        lb.zoo_runs(zoo_copy.parents[2])
    assert str(zoo_copy / "config.json") in str(exc.value)
    err = _leaderboard_error(capsys, zoo_copy.parents[2], tmp_path / "out")
    assert str(zoo_copy / "config.json") in err and re.search(expected, err)


def test_a_truncated_config_or_a_run_on_a_test_seed_is_refused(zoo_copy):
    zoo, path = zoo_copy.parents[2], zoo_copy / "config.json"
    text = path.read_text()
    path.write_text(text[:100])
    with pytest.raises(ValueError, match=f"{re.escape(str(path))}: not valid JSON .*Unterminated string"):
        lb.zoo_runs(zoo)
    path.write_text(text)
    _edit_config(zoo_copy, lambda c: c.update(seed=lb.TEST_SEED, n_envs=1))
    zoo_copy.rename(zoo_copy.with_name(f"seed{lb.TEST_SEED}"))
    with pytest.raises(ValueError, match="leaderboard test seeds"):
        lb.check_seeds(lb.zoo_runs(zoo), 1)


@pytest.mark.parametrize("line, expected", [
    ("abc,seed100000,nan,nan,0", "line 2: timesteps: expected an integer >= 0, got 'abc'"),
    ("-1,seed100000,nan,nan,0", "line 2: timesteps: expected an integer >= 0"),
    ("100000,step,nan,nan,0", "line 2: case: expected a validation case named seed<k>"),
    ("100000,seed100000,x,nan,0", "line 2: t_target: expected a finite number >= 0"),
    ("100000,seed100000,nan,inf,0", "line 2: ratio: expected a finite number >= 0"),
    ("100000,seed100000,nan,nan,maybe", "line 2: settled: expected True/False/1/0"),
    ("100000,seed100000,nan", "line 2: expected 5 cells"),
    ("100000,seed100000,nan,nan,0,1", "line 2: expected 5 cells"),
    ("100000,seed100001,nan,nan,0", "line 3: timesteps 100000, case seed100001: a second row"),
])
def test_a_broken_evaluations_csv_is_an_error_naming_the_file_line_and_column(zoo_copy, line, expected):
    path = zoo_copy / "evaluations.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], line] + lines[2:]) + "\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}, {expected}")):
        lb.zoo_runs(zoo_copy.parents[2])
    with pytest.raises(ValueError, match=re.escape(f"{path}, {expected}")):
        lc.plot_all(zoo_copy.parents[2], zoo_copy.parents[3] / "curves")


def test_the_repository_zoo_reads_cleanly():
    runs = lb.zoo_runs(REPO_RUN.parents[2])
    assert runs and all(r.training_seeds and r.validation_seeds for r in runs)


@pytest.mark.parametrize("where, problem", [
    ("curves", "out: cannot make the output folder '{out}/curves': it is a file"),
    ("curves/reference.json", "{out}/curves/reference.json: a folder where the reference cache (a file) goes"),
])
def test_a_curves_folder_in_the_way_is_refused_before_any_case_runs(tmp_path, capsys, zoo_copy, monkeypatch, where,
                                                                   problem):
    """A file at <out>/curves (or a folder at its reference.json) was an error after every case ran
    and the leaderboard's files were written: the curves are drawn last."""
    from benchmarks import run

    out = tmp_path / "o"
    (out / where).parent.mkdir(parents=True, exist_ok=True)
    (out / where).mkdir() if where.endswith(".json") else (out / where).write_text("")
    monkeypatch.setattr(run, "run_suite", lambda *a, **k: pytest.fail("a case ran"))
    argv = [a for a in FAST if a != "--no-curves"]
    assert lb.main(["--zoo", str(zoo_copy.parents[2]), "--out", str(out), *argv]) == 2
    assert problem.format(out=out) in capsys.readouterr().err
    assert not (out / "leaderboard.md").exists() and not (out / "thesis").exists()


@pytest.mark.parametrize("name", ["results.csv", "aggregate.csv", "leaderboard.md", "leaderboard.md.tmp"])
def test_a_folder_in_the_place_of_a_leaderboard_file_is_refused_before_any_case_runs(tmp_path, capsys, zoo_copy,
                                                                                     name):
    """It was an IsADirectoryError, exit 1, after every case ran."""
    out = tmp_path / "o"
    (out / name).mkdir(parents=True)
    err = _leaderboard_error(capsys, zoo_copy.parents[2], out)
    assert f"out: '{out / name}' is a directory; the leaderboard writes a file there" in err


def test_reps_is_checked_before_any_case_runs(tmp_path, capsys, zoo_copy):
    for reps in ("5", "0", "-3", "2000000"):
        assert "reps: expected an integer in [10, " in _leaderboard_error(capsys, zoo_copy.parents[2], tmp_path / "o",
                                                                          "--reps", reps)


def test_learning_curves_command_line_errors_and_a_corrupt_reference_cache(tmp_path, capsys, zoo_copy):
    zoo = zoo_copy.parents[2]
    assert lc.main(["--zoo", str(tmp_path / "nozoo"), "--out", str(tmp_path / "c")]) == 2
    assert "zoo: expected a folder" in capsys.readouterr().err
    assert lc.main(["--zoo", str(tmp_path / "zoo" / "PMSMTorque"), "--out", str(tmp_path / "c")]) == 2
    assert "holds no run folder" in capsys.readouterr().err
    (tmp_path / "afile").write_text("")
    assert lc.main(["--zoo", str(zoo), "--out", str(tmp_path / "afile")]) == 2
    assert "out: cannot make the output folder" in capsys.readouterr().err
    out = tmp_path / "lc3"
    out.mkdir()
    (out / "reference.json").write_text('{"a":\n')
    with pytest.warns(UserWarning, match=re.escape(f"{out / 'reference.json'}: not valid JSON")):
        assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 0
    cache = json.loads((out / "reference.json").read_text())
    assert cache and all(k.startswith("qtoc/PMSMTorque-v0|continuous|") for k in cache)
    assert (out / "PMSMTorque.png").is_file()
    (tmp_path / "lc4" / "reference.json").mkdir(parents=True)
    assert lc.main(["--zoo", str(zoo), "--out", str(tmp_path / "lc4")]) == 2
    assert "reference.json: a folder where the reference cache (a file) goes" in capsys.readouterr().err
    _edit_config(zoo_copy, lambda c: c.update(env_kwargs="continuous"))
    assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 2
    assert f"{zoo_copy / 'config.json'}: env_kwargs" in capsys.readouterr().err


@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0])
def test_a_reference_cache_with_a_non_finite_or_negative_time_is_computed_again(tmp_path, zoo_copy, value):
    """A reference.json entry with t_min_band NaN (JSON's NaN, as Python's json reads and writes it),
    Infinity or -1 was taken: the reference line was left out of the figure without a word (its
    median NaN) and the NaN written back into the cache. Now the cache is computed again, with a
    warning naming it, and holds finite times."""
    zoo, out = zoo_copy.parents[2], tmp_path / "curves"
    assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 0
    path = out / "reference.json"
    good = json.loads(path.read_text())
    key = next(iter(good))
    path.write_text(json.dumps(dict(good, **{key: dict(good[key], t_min_band=value)})))
    with pytest.warns(UserWarning, match=re.escape(f"{path}: not a reference cache")):
        assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 0
    assert json.loads(path.read_text()) == good and "NaN" not in path.read_text()


def test_a_reference_that_never_settles_is_cached_as_null_and_an_older_nan_is_read(tmp_path, zoo_copy, monkeypatch):
    """A reference run that never settles has t_target NaN: it was written into reference.json as
    NaN (not JSON). Now null; a cache of an earlier version, with NaN, is still read."""
    from benchmarks import episode

    zoo, out = zoo_copy.parents[2], tmp_path / "curves"
    real = episode.run_case
    monkeypatch.setattr(episode, "run_case", lambda case, ctl: dict(real(case, ctl), t_target=math.nan))
    assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 0
    path = out / "reference.json"
    cache = json.loads(path.read_text())
    assert cache and all(c["t_target"] is None for c in cache.values()) and "NaN" not in path.read_text()
    path.write_text(json.dumps({k: dict(c, t_target=math.nan) for k, c in cache.items()}))
    monkeypatch.setattr(episode, "run_case", lambda case, ctl: pytest.fail("the cache was not read"))
    assert lc.main(["--zoo", str(zoo), "--out", str(out)]) == 0


def test_learning_curves_are_written_atomically_and_a_killed_writers_temporary_is_removed(tmp_path, zoo_copy,
                                                                                         monkeypatch):
    """The figures were written in place (fig.savefig(path)): a kill while drawing left a part of a
    PNG under its name. Now through a temporary file (plots.write_png), and the next run removes
    what a killed one left."""
    import os

    from qtoc_envs import files

    out = tmp_path / "curves"
    out.mkdir()
    stale = out / f".PMSMTorque.png.{2 ** 31 - 1}@{files.host()}.tmp"
    stale.write_bytes(b"\x89PNG cut")
    real, replaced = os.replace, []
    monkeypatch.setattr(os, "replace", lambda src, dst: (replaced.append(Path(dst).name), real(src, dst)))
    assert lc.main(["--zoo", str(zoo_copy.parents[2]), "--out", str(out)]) == 0
    assert "PMSMTorque.png" in replaced and not stale.exists()
    assert sorted(p.name for p in out.iterdir()) == ["PMSMTorque.png", "reference.json"]


def test_a_zoo_seed_entry_must_be_the_folder_of_its_seed(tmp_path, zoo_copy):
    """A file named seed* in the zoo was skipped silently, and a folder seed1 holding a seed-0
    run was taken as it was: both are errors naming the path."""
    zoo = tmp_path / "zoo"
    renamed = zoo_copy.with_name("seed1")
    zoo_copy.rename(renamed)
    with pytest.raises(ValueError, match=r"config.json says seed 0; the folder must be seed0"):
        lb.zoo_runs(zoo)
    renamed.rename(zoo_copy)
    (zoo_copy.parent / "seed7").write_text("")
    with pytest.raises(ValueError, match=r"seed7 is a file where the zoo keeps run folders"):
        lb.zoo_runs(zoo)
    (zoo_copy.parent / "seed7").unlink()
    assert [r.seed for r in lb.zoo_runs(zoo)] == [0]
