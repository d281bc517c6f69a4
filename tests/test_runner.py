"""benchmarks.run: suites, policy specs, atomic case-by-case results and resuming."""
from __future__ import annotations

import json
import os
import math
import textwrap

import numpy as np
import pytest

from benchmarks import policies
from benchmarks.episode import run_case
from benchmarks.run import main, run_suite
from benchmarks.scenarios import LOAD_STEP_WINDOW, cases, resolve_env

ENVS = ["DoubleIntegrator", "AbstractTwoMass"]      # short episodes
MAX_TIME = 2e-3                                    # ≈ 65 steps per case


@pytest.fixture()
def helper_module(tmp_path, monkeypatch):
    """An importable module with a counting policy, a factory and an interrupting policy."""
    (tmp_path / "bench_helpers.py").write_text(textwrap.dedent("""
        import numpy as np

        class Counting:
            '''Always the middle switching state 1 (u = 0) of the abstract systems' finite
            actuation, Discrete(3); counts the cases (resets) it was run on.'''
            def __init__(self):
                self.resets = 0
            def reset(self):
                self.resets += 1
            def predict(self, obs, deterministic=True):
                return 1, None

        COUNTING = Counting()

        def factory(env):
            space = env.action_space
            class Zero:
                def predict(self, obs, deterministic=True):
                    return (1 if hasattr(space, "n") else np.zeros(space.shape, dtype=np.float32)), None
            return Zero()

        class Interrupting(Counting):
            '''Raises KeyboardInterrupt inside the episode of its LIMIT-th case.'''
            LIMIT = 3
            def predict(self, obs, deterministic=True):
                if self.resets >= self.LIMIT:
                    raise KeyboardInterrupt
                return 1, None

        INTERRUPTING = Interrupting()
        NOT_A_POLICY = 42
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib
    import sys
    sys.modules.pop("bench_helpers", None)
    return importlib.import_module("bench_helpers")


def _rows(out):
    return json.loads((out / "results.json").read_text())["rows"]


def test_suites_cover_every_env_scenario_and_actuation():
    from qtoc_envs.tasks import TASKS
    thesis = cases("thesis")
    expected = {(e, a, s) for e, t in TASKS.items() for a in ("finite", "continuous") for s in t.scenarios}
    assert {(c.env_id, c.actuation, c.name) for c in thesis} == expected
    ls = [c for c in thesis if c.name == "load_step"]
    assert ls and all(math.isclose(c.duration, TASKS[c.env_id].scenarios["load_step"].load_step[0]
                                   + LOAD_STEP_WINDOW) for c in ls)
    rnd = cases("random", ["PMSMSpeed"], ["finite"], n_random=5, seed=10)
    assert [c.seed for c in rnd] == [10, 11, 12, 13, 14] and all(c.scenario is None for c in rnd)
    assert resolve_env("PMSMSpeed-v0") == resolve_env("qtoc/PMSMSpeed-v0") == "qtoc/PMSMSpeed-v0"
    with pytest.raises(ValueError, match="--env"):
        resolve_env("Nope")
    with pytest.raises(ValueError, match="suite"):
        cases("other")


def test_random_cases_start_the_same_for_every_policy():
    import gymnasium as gym
    import qtoc_envs  # noqa: F401
    c = cases("random", ["PMSMSpeed"], ["continuous"], n_random=2)[1]
    starts = []
    for _ in range(2):
        env = gym.make(c.env_id, actuation=c.actuation)
        obs, _ = env.unwrapped.reset(**c.reset_kwargs())
        starts.append(obs)
    np.testing.assert_array_equal(*starts)


def test_policy_spec_kinds(helper_module):
    assert policies.kind("zero") == "registry"
    assert policies.kind("bench_helpers:COUNTING") == "module"
    assert policies.kind("ppo:runs/x/model.zip") == "sb3" and policies.kind("model.zip") == "sb3"
    import gymnasium as gym
    env = gym.make("qtoc/DoubleIntegrator-v0")
    assert policies.build("bench_helpers:COUNTING", env) is helper_module.COUNTING
    assert hasattr(policies.build("bench_helpers:factory", env), "predict")
    with pytest.raises(ValueError, match="predict"):
        policies.build("bench_helpers:NOT_A_POLICY", env)
    with pytest.raises(ValueError, match="no attribute"):
        policies.build("bench_helpers:missing", env)
    with pytest.raises(ValueError, match="cannot import"):
        policies.build("no_such_module_xyz:thing", env)


def test_module_attr_policy_runs_and_matches_the_registered_zero(helper_module, tmp_path):
    c = cases("thesis", ["DoubleIntegrator"], ["continuous"], max_time=MAX_TIME)[0]
    mine = run_case(c, "bench_helpers:factory")
    ref = run_case(c, "zero")
    assert mine["status"] == ref["status"] == "ok", (mine.get("error"), ref.get("traceback"))
    for k in ("x1.step", "violations", "overshoot_pct", "steps"):
        assert mine[k] == ref[k]
    bad = run_case(c, "bench_helpers:NOT_A_POLICY")
    assert bad["status"] == "error" and "predict" in bad["error"]


def test_interrupted_run_resumes_without_repeating_or_losing_cases(helper_module, tmp_path):
    out = tmp_path / "res"
    specs = ["zero", "bench_helpers:COUNTING"]
    all_keys = {f"{c.key}|{s}" for c in cases("thesis", ENVS, ["finite"], max_time=MAX_TIME) for s in specs}
    seen = []

    def stop_after_three(key, row):
        seen.append(key)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_suite("thesis", envs=ENVS, policy_specs=specs, actuations=["finite"], out=out, max_time=MAX_TIME,
                  plots=False, after_each=stop_after_three)
    first = _rows(out)
    assert set(first) == set(seen) and len(first) == 3           # written case by case
    stamps = {k: r["finished_at"] for k, r in first.items()}
    again = []
    run_suite("thesis", envs=ENVS, policy_specs=specs, actuations=["finite"], out=out, max_time=MAX_TIME,
              plots=False, after_each=lambda k, r: again.append(k))
    final = _rows(out)
    assert set(final) == all_keys                                 # nothing lost
    assert set(again) == all_keys - set(seen)                     # nothing repeated
    assert all(final[k]["finished_at"] == t for k, t in stamps.items())
    assert all(r["status"] == "ok" for r in final.values())
    md = (out / "results.md").read_text()
    assert "qtoc/DoubleIntegrator-v0" in md and "`bench_helpers:COUNTING`" in md
    csv_lines = (out / "results.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + len(all_keys)
    # a third run has nothing left to do
    third = []
    run_suite("thesis", envs=ENVS, policy_specs=specs, actuations=["finite"], out=out, max_time=MAX_TIME,
              plots=False, after_each=lambda k, r: third.append(k))
    assert third == []


def test_interrupt_inside_a_policy_keeps_finished_cases(helper_module, tmp_path):
    out = tmp_path / "res2"
    spec = "bench_helpers:INTERRUPTING"
    keys = {f"{c.key}|{spec}" for c in cases("thesis", ENVS, max_time=MAX_TIME)}
    with pytest.raises(KeyboardInterrupt):
        run_suite("thesis", envs=ENVS, policy_specs=[spec], out=out, max_time=MAX_TIME, plots=False)
    done = set(_rows(out))
    assert len(done) == 2 and done < keys          # the third, interrupted, case is not written
    helper_module.INTERRUPTING.LIMIT = 10 ** 9
    run_suite("thesis", envs=ENVS, policy_specs=[spec], out=out, max_time=MAX_TIME, plots=False)
    assert set(_rows(out)) == keys


def test_cli_writes_the_three_files_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["--suite", "thesis", "--env", "DoubleIntegrator", "--policy", "zero", "random",
               "--out", str(out), "--max-time", str(MAX_TIME), "--jobs", "1", "--no-plots"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| step | finite | `zero` |" in printed and "| step | continuous | `random` |" in printed
    for name in ("results.json", "results.csv", "results.md"):
        assert (out / name).exists()
    data = json.loads((out / "results.json").read_text())
    assert data["bounds"]["qtoc/DoubleIntegrator-v0|finite|step"]["bound"] == "DI (5.11)"
    capsys.readouterr()
    assert main(["--env", "DoubleIntegrator", "--out", str(out), "--max-time", "0.001", "--no-plots"]) == 2
    assert "holds results with max_time=0.002, this run has 0.001" in capsys.readouterr().err


def test_plots_from_saved_traces(tmp_path):
    out = tmp_path / "plots"
    run_suite("thesis", envs=["DoubleIntegrator"], actuations=["finite"], policy_specs=["zero"], out=out,
              max_time=MAX_TIME, plots=True)
    files = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert files == ["DoubleIntegrator_finite.png", "DoubleIntegrator_finite_zero.png"]
    assert all((out / "plots" / f).stat().st_size > 10_000 for f in files)


def test_saved_sb3_model_path(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    env = gym.make("qtoc/DoubleIntegrator-v0", actuation="continuous")
    path = tmp_path / "model.zip"
    sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu").save(path)
    c = cases("thesis", ["DoubleIntegrator"], ["continuous"], max_time=MAX_TIME)[0]
    for spec in (str(path), f"ppo:{path}"):
        row = run_case(c, spec)
        assert row["status"] == "ok" and row["steps"] > 10
    other = cases("thesis", ["AbstractTwoMass"], ["finite"], max_time=MAX_TIME)[0]
    assert run_case(other, str(path))["status"] == "n/a"          # spaces do not match


def test_one_run_per_output_folder(tmp_path):
    from benchmarks.run import Store
    meta = {"suite": "thesis", "max_time": None, "observation": "full", "seed": 0, "command": ""}
    first = Store(tmp_path, meta)
    with pytest.raises(ValueError, match="another benchmark run"):
        Store(tmp_path, meta)
    first.close()
    Store(tmp_path, meta).close()


def test_an_empty_out_or_a_robustness_folder_is_a_usage_error(tmp_path, capsys, monkeypatch):
    """``--out ''`` ran into results/<suite> (``args.out or …``), and a benchmark into a
    benchmarks.robustness folder replaced its results.csv (the table robustness.md describes):
    both are refusals of ``out`` (exit 2) before any case, the folder as it was."""
    monkeypatch.chdir(tmp_path)
    assert main([*QUICK, "--policy", "zero", "--out", ""]) == 2
    assert "out: expected a folder path, got ''" in capsys.readouterr().err and not (tmp_path / "results").exists()
    out = tmp_path / "robust"
    out.mkdir()
    (out / "results.csv").write_text("the robustness rows\n")
    (out / "robustness.md").write_text("| table |\n")
    assert main([*QUICK, "--policy", "zero", "--out", str(out)]) == 2
    assert f"out: {str(out)!r} is a robustness folder (robustness.md)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "robustness.md"]
    assert (out / "results.csv").read_text() == "the robustness rows\n"


def test_a_busy_folder_or_one_of_another_configuration_is_a_usage_error(tmp_path, capsys):
    """A folder another run writes, or one that holds rows of another configuration, was a
    SystemExit of status 1 (agents.train refuses its folders with 2): both are now refusals of
    ``--out`` (exit 2, naming it), with the folder as it was."""
    from benchmarks.run import Store
    out = tmp_path / "o"
    assert main(["--suite", "random", "--cases", "1", *QUICK, "--policy", "zero", "--out", str(out)]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".lock"}
    assert main([*QUICK, "--policy", "zero", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"out: {str(out)!r} holds results with suite='random', this run has 'thesis'" in err
    holder = Store(out, {"suite": "random", "max_time": MAX_TIME, "observation": "full", "seed": 0, "command": ""})
    try:
        assert main(["--suite", "random", "--cases", "1", *QUICK, "--policy", "zero", "--out", str(out)]) == 2
        assert f"out: {str(out)!r}: another benchmark run (pid {os.getpid()}) is writing there" in capsys.readouterr().err
    finally:
        holder.close()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".lock"} == before


@pytest.mark.parametrize("argv,message", [
    (["--jobs", "0"], "jobs: expected an integer in [1, 256], got 0"),
    (["--jobs", "-3"], "jobs: expected an integer in [1, 256], got -3"),
    (["--out", "{file}/sub"], "out: cannot make the output folder"),
])
def test_cli_refuses_bad_jobs_and_an_output_folder_it_cannot_make(tmp_path, capsys, argv, message):
    """--jobs 0 and --jobs -3 ran the whole suite in this process; an --out below a file was a
    FileExistsError/NotADirectoryError traceback. Both are now a named error, rc 2, before any case."""
    from benchmarks.leaderboard import main as leaderboard_main
    from benchmarks.run import main

    (tmp_path / "file").write_text("")
    argv = [a.replace("{file}", str(tmp_path / "file")) for a in argv]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "out")]
    for entry in (main, leaderboard_main):
        assert entry(["--env", "DoubleIntegrator", "--max-time", str(MAX_TIME), *out, *argv]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_unknown_policy_name_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="fit none"):
        run_suite("thesis", envs=["DoubleIntegrator"], policy_specs=["no_such_controller"], out=tmp_path,
                  max_time=MAX_TIME, plots=False)


def test_default_set_leaves_out_policies_that_track_their_own_reference(tmp_path):
    """pi_sqtoc controls ω_l from its constructor's reference, not the env's T_s: registered
    benchmark=False, it is not in the default set, but runs when named."""
    import gymnasium as gym

    import baselines
    from benchmarks.run import _policy_specs
    env = gym.make("qtoc/TwoMassTorsion-v0", actuation="continuous")
    assert "pi_sqtoc" in baselines.available(env)
    assert "pi_sqtoc" not in baselines.available(env, benchmark=True)
    assert "sqtoc" in baselines.available(env, benchmark=True)
    case = cases("thesis", ["TwoMassTorsion"], ["continuous"], max_time=MAX_TIME)[0]
    seen: set[str] = set()
    default = _policy_specs(case, None, seen)
    assert "sqtoc" in default and "pi_sqtoc" not in default and "pi_sqtoc" in seen
    assert _policy_specs(case, ["pi_sqtoc"], set()) == ["pi_sqtoc"]
    row = run_case(case, "pi_sqtoc")
    assert row["status"] == "ok", row.get("traceback")


def _run_edit_rerun(tmp_path, edit) -> tuple[dict, list[str], dict]:
    """Run one short case, apply ``edit(data)`` to its results.json, run again: (data before
    the rerun, keys the rerun ran, data after)."""
    out = tmp_path / "res"
    kw = dict(envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"], out=out,
              max_time=MAX_TIME, plots=False)
    run_suite("thesis", **kw)
    data = json.loads((out / "results.json").read_text())
    edit(data)
    (out / "results.json").write_text(json.dumps(data))
    again: list[str] = []
    run_suite("thesis", after_each=lambda k, r: again.append(k), **kw)
    return data, again, json.loads((out / "results.json").read_text())


def test_bounds_of_another_version_are_recomputed_rows_kept(tmp_path):
    from benchmarks.bounds import VERSION
    good = {}

    def stale(data):
        key, b = next(iter(data["bounds"].items()))
        good[key] = dict(b)
        b.update(version=VERSION - 1, t_min_band=123.0)
    _, again, after = _run_edit_rerun(tmp_path, stale)
    (key, b), = good.items()
    assert b["version"] == VERSION
    assert again == []                                       # the policy rows are not repeated
    assert after["bounds"][key] == b


def test_pmsm_torque_band_holds_the_finite_set_ripple():
    """The PMSMTorque band floor (tasks.FS_TORQUE_STEP = hû_FS/τ_0, thesis-notes §14: 0.919 N m) holds
    FS-MPC's inherent ripple: its time-to-target is the step's, not the last ripple excursion's
    (with the old 0.2 N m floor: 2.95 ms for fs_mpc, never for fs_mpc_current)."""
    from qtoc_envs.tasks import FS_TORQUE_STEP
    assert FS_TORQUE_STEP == pytest.approx(0.919, abs=2e-3)
    picked = (cases("thesis", ["PMSMTorque"], ["finite"])
              + cases("random", ["PMSMTorque"], ["finite"], n_random=3, seed=1))
    for c in picked:
        for spec in ("fs_mpc", "fs_mpc_current"):
            row = run_case(c, spec)
            assert row["status"] == "ok", row.get("traceback")
            assert row["T_e.band"] >= FS_TORQUE_STEP
            assert row["t_target"] is not None and row["t_target"] < 0.6e-3, (c.key, spec, row["t_target"])
            assert 0.0 < row["T_e.ripple"] <= 2.0 * row["T_e.band"]


def test_env_info_band_is_public_per_reference_and_shared_by_the_episode():
    """info["band"] (scalar and vector env): per reference name, SI, max(2 % of the initial
    error, the task's floor), from reset on, the same values in every info of the episode (a
    fresh dict each time: Gymnasium's checker warns about infos sharing objects)."""
    import gymnasium as gym

    from qtoc_envs.tasks import TASKS
    for env_id, task in TASKS.items():
        env = gym.make(env_id, actuation="finite")
        core = env.unwrapped.core
        obs, info = env.reset(seed=3)
        x = np.array([[info["state"][n] for n in core.state_names]])
        sig = core.task.signals(x, core.params)
        expected = {n: max(0.02 * abs(info["reference"][n] - sig[c.signal][0]), c.band_floor)
                    for n, c in task.controlled.items()}
        assert set(info["band"]) == set(core.ref_names) == set(expected)
        for n in expected:
            assert info["band"][n] == pytest.approx(expected[n], rel=1e-12)
        _, _, _, _, info2 = env.step(env.action_space.sample())
        assert info2["band"] == info["band"] and info2["band"] is not info["band"]
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=3)
    _, vinfo = venv.reset(seed=5)
    for i in range(3):
        env = gym.make("qtoc/PMSMSpeed-v0")
        _, info = env.reset(seed=5 + i)
        assert vinfo["_band"][i] and vinfo["band"]["omega"][i] == pytest.approx(info["band"]["omega"], rel=1e-12)


def test_rows_measured_with_another_band_are_rerun(tmp_path):
    """A changed band floor (task table) invalidates the finished rows of the cases it changes."""
    def halve(data):
        next(iter(data["rows"].values()))["x1.band"] *= 0.5
    data, again, after = _run_edit_rerun(tmp_path, halve)
    key = next(iter(data["rows"]))
    assert again == [key] and after["rows"][key]["x1.band"] == 2 * data["rows"][key]["x1.band"]


# ----------------------------------------------------------------------------- batched cases
_TIMED = ("decision_us_median", "decision_us_p99", "rtf", "wall_s", "finished_at", "traceback")


def _untimed(row: dict) -> list:
    """A row's items without the timing fields, NaN as a string (so that rows compare with ==)."""
    return [(k, "nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items() if k not in _TIMED]


def _batched_equals_scalar(monkeypatch, cs, spec) -> list[dict]:
    """run_cases(cs, spec) as one batch (run_case, the fallback, refused while it runs) equals
    run_case on each case: the same fields in the same order, every non-timing value equal."""
    import benchmarks.episode as episode

    from benchmarks.episode import batchable, run_cases

    assert batchable(cs)
    scalar = [run_case(c, spec) for c in cs]
    with monkeypatch.context() as m:
        m.setattr(episode, "run_case", lambda *a, **k: pytest.fail("run_cases fell back to run_case"))
        batch = run_cases(cs, spec)
    assert [r["key"] for r in batch] == [r["key"] for r in scalar]
    for s, b in zip(scalar, batch):
        assert list(s) == list(b) and _untimed(s) == _untimed(b), s["key"]
        assert (s["status"] == "ok") == (b.get("decision_us_median", 0) > 0)
    return batch


@pytest.mark.parametrize("env_id, actuation, spec", [
    ("DoubleIntegrator", "continuous", "export:agents/zoo/DoubleIntegrator/ppo/seed0"),   # holds actions (K = 5)
    ("DoubleIntegrator", "finite", "export:agents/zoo/DoubleIntegrator/ppo_finite/seed0"),
    ("AbstractTwoMass", "finite", "sqtoc"),
    ("PMSMTorque", "continuous", "cs_mpc"),                  # duty cycles
    ("PMSMSpeed", "finite", "fs_mpc"),                       # switching states
    ("PMSMPosition", "continuous", "sqtoc"),
    ("PMSMSpeed", "continuous", "random"),                   # the 4th case trips on |i|
    ("IMFlux", "finite", "fs_mpc"),
    ("TwoMassTorsion", "continuous", "export:agents/zoo/TwoMassTorsion/ppo/seed0"),  # command="torque"
])
def test_batched_cases_equal_the_scalar_runs(monkeypatch, env_id, actuation, spec):
    """The leaderboard's batched path (one vector env, one policy object per case) gives every
    non-timing column of the scalar path, for controllers and zoo agents, both actuations, a trip."""
    cs = cases("random", [env_id], [actuation], 4, 1000, MAX_TIME)
    rows = _batched_equals_scalar(monkeypatch, cs, spec)
    assert all(r["status"] == "ok" for r in rows)
    if spec == "random":
        assert [r["tripped"] for r in rows] == [None, None, None, "i_mag"] and rows[3]["steps"] < rows[0]["steps"]


@pytest.fixture()
def batch_helpers(tmp_path, monkeypatch):
    """Factories of policies that fail: one raises inside the episode of some cases, one returns
    an invalid action; and one shared policy object."""
    (tmp_path / "batch_helpers.py").write_text(textwrap.dedent("""
        import numpy as np

        def flaky(env):
            class Flaky:
                '''The middle action; raises at its 10th decision on cases that start with x0 > 0.'''
                def reset(self):
                    self.calls, self.first = 0, None
                def predict(self, obs, deterministic=True):
                    self.first = obs[0] if self.first is None else self.first
                    self.calls += 1
                    if self.calls == 10 and self.first > 0:
                        raise ValueError(f"flaky at x0 = {self.first:.3f}")
                    return 1, None
            return Flaky()

        def invalid(env):
            class Invalid:
                def predict(self, obs, deterministic=True):
                    return 7, None
            return Invalid()

        class Pulse:
            '''The top action for its first 5 decisions of a case, then the bottom one.'''
            def reset(self):
                self.k = 0
            def predict(self, obs, deterministic=True):
                self.k += 1
                return (2 if self.k <= 5 else 0), None

        SHARED = Pulse()
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib
    import sys
    sys.modules.pop("batch_helpers", None)
    return importlib.import_module("batch_helpers")


def test_batched_cases_keep_error_rows_and_fall_back_where_they_cannot_batch(monkeypatch, batch_helpers):
    """A policy that raises in some cases gives those cases' error rows, the others run on; an
    invalid action (the vector step raises) and one policy object shared by every case (its
    state would mix the cases) run the cases one by one: the scalar rows in every case."""
    from benchmarks.episode import run_cases

    cs = cases("random", ["DoubleIntegrator"], ["finite"], 6, 1000, MAX_TIME)
    rows = _batched_equals_scalar(monkeypatch, cs, "batch_helpers:flaky")
    status = [r["status"] for r in rows]
    assert "error" in status and "ok" in status
    assert all(r["error"].startswith("ValueError: flaky at x0 = ") for r in rows if r["status"] == "error")
    for spec in ("batch_helpers:invalid", "batch_helpers:SHARED"):
        scalar = [run_case(c, spec) for c in cs]
        batch = run_cases(cs, spec)
        assert [_untimed(r) for r in batch] == [_untimed(r) for r in scalar]
    assert {r["status"] for r in batch} == {"ok"} and {r["status"] for r in scalar} == {"ok"}
    assert {run_case(c, "batch_helpers:invalid")["status"] for c in cs} == {"error"}


def test_random_suite_runs_its_policies_in_batches(tmp_path, monkeypatch):
    """The runner joins a random suite's cases of one env, actuation and policy into batches of
    at most BATCH cases (the thesis cases run one by one), their bounds likewise, and writes
    every row and bound."""
    import benchmarks.run as run

    sizes = []
    real = run.run_cases
    monkeypatch.setattr(run, "BATCH", 3)
    monkeypatch.setattr(run, "run_cases", lambda cs, *a: sizes.append(len(cs)) or real(cs, *a))
    store = run_suite("random", envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"],
                      out=tmp_path / "r", n_cases=5, max_time=MAX_TIME, plots=False)
    assert sorted(sizes) == [2, 3]
    assert sorted(r["case"] for r in store.rows.values()) == [f"seed{k}" for k in range(5)]
    assert {r["status"] for r in store.rows.values()} == {"ok"}
    assert len(store.bounds) == 5 and all(b.get("t_min_band") for b in store.bounds.values())
    assert set(_rows(tmp_path / "r")) == set(store.rows)


def test_next_task_lets_no_two_workers_build_one_env_variant():
    from benchmarks.run import next_task

    a, b = ("A", "finite", "full", ()), ("B", "finite", "full", ())
    queue = [(a, "t1"), (a, "t2"), (None, "bound"), (b, "t3")]
    assert next_task(queue, [a], set()) == 2                     # a bound task never waits
    assert next_task([(a, "t1"), (b, "t3")], [a], set()) == 1    # a is being built: b's leader goes
    assert next_task([(a, "t1"), (b, "t3")], [a], {a}) == 0      # a is built: its cases go in order
    assert next_task([(a, "t1"), (a, "t2")], [a], set()) == 0    # nothing else: no idle worker
    assert next_task([(a, "t1")], [], set()) == 0


def test_warm_key_is_the_env_variant(tmp_path):
    from benchmarks.run import warm_key

    c = cases("thesis", ["TripleIntegrator"])[0]
    assert warm_key(("bound", c, "all")) is None
    k = warm_key(("row", c, "sqtoc", "full", str(tmp_path)))
    assert k == (c.env_id, c.actuation, "full", ())
    assert warm_key(("rows", [c, c], "zero", "full", str(tmp_path))) == k
    assert warm_key(("row", c, "sqtoc", "measured", str(tmp_path))) != k


def test_store_writes_when_due(tmp_path, monkeypatch):
    import benchmarks.run as run

    meta = {"suite": "random", "max_time": None, "observation": "full", "seed": 0, "command": ""}
    c1, c2 = cases("random", ["TripleIntegrator"], ["finite"], 2, max_time=2e-3)
    r1, r2 = run_case(c1, "zero"), run_case(c2, "zero")
    store = run.Store(tmp_path, meta)
    try:
        store.add("row", "k1", r1)
        store.save_due()                                     # the first write is due at once
        assert set(json.loads((tmp_path / "results.json").read_text())["rows"]) == {"k1"}
        store.add("row", "k2", r2)
        store.save_due()                                     # not yet: SAVE_MIN_S since the last
        assert set(json.loads((tmp_path / "results.json").read_text())["rows"]) == {"k1"}
        monkeypatch.setattr(run, "SAVE_MIN_S", 0.0)
        store._save_s = 0.0
        store.heartbeat()                                    # the workers' wait loop writes it
        assert set(json.loads((tmp_path / "results.json").read_text())["rows"]) == {"k1", "k2"}
        mtime = (tmp_path / "results.json").stat().st_mtime_ns
        store.save_due()                                     # nothing new: nothing written
        assert (tmp_path / "results.json").stat().st_mtime_ns == mtime
    finally:
        store.close()


# ----------------------------------------------------------------------------- the command line's inputs
QUICK = ["--env", "DoubleIntegrator", "--actuation", "continuous", "--max-time", str(MAX_TIME), "--jobs", "1",
         "--no-plots"]


@pytest.mark.parametrize("spec, message", [
    ("{dir}/none.zip", "no saved model at"),
    ("ppo:{dir}/none.zip", "no saved model at"),
    ("nosuchmod_xyz:X", "cannot import module 'nosuchmod_xyz'"),
    ("os:path", "expected an object with predict(obs) or a factory f(env), got module"),
    ("bench_helpers:Nope", "has no attribute 'Nope'"),
    ("nosuch", "fit none of the selected envs/actuations"),
])
def test_a_policy_that_cannot_be_loaded_is_an_error_before_anything_runs(helper_module, tmp_path, capsys, spec,
                                                                          message):
    """--policy none.zip (or ppo:none.zip, nosuchmod:X, os:path, mypol:Nope) ran every case into
    an error row and exited 0; --policy nosuch wrote empty results (suite thesis) that a later
    --suite random run on the folder was refused for. Each is exit 2 naming --policy now, and the
    folder is not made."""
    spec = spec.replace("{dir}", str(tmp_path))
    out = tmp_path / "p"
    assert main([*QUICK, "--policy", spec, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--policy {spec!r}" in err or "--policy: ['nosuch']" in err
    assert message in err and not out.exists()
    assert main(["--suite", "random", "--cases", "1", *QUICK, "--policy", "zero", "--out", str(out)]) == 0


def test_an_export_spec_without_a_run_is_a_usage_error(tmp_path, capsys):
    """export:<no run folder> was a ValueError traceback (main read the spec before its guard)."""
    with pytest.raises(SystemExit) as e:
        main([*QUICK, "--policy", f"export:{tmp_path}/none", "--out", str(tmp_path / "p")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "usage: python -m benchmarks.run" in err and "export: expects a run folder" in err
    assert not (tmp_path / "p").exists()


def test_a_folder_without_rows_takes_any_configuration(tmp_path):
    """A folder an earlier, rejected invocation left with empty results (meta.suite "thesis") is
    taken by a random run; its bounds, of the other configuration, are not."""
    from benchmarks.tables import write_json

    out = tmp_path / "o"
    out.mkdir()
    write_json(out / "results.json", {"suite": "thesis", "max_time": 1.0, "observation": "full", "seed": 0},
               {}, {"qtoc/DoubleIntegrator-v0|continuous|seed0": {"t_min": None, "t_min_band": None, "bound": None}})
    store = run_suite("random", envs=["DoubleIntegrator"], actuations=["continuous"], policy_specs=["zero"],
                      out=out, n_cases=1, max_time=MAX_TIME, plots=False)
    assert store.meta["suite"] == "random" and store.bounds["qtoc/DoubleIntegrator-v0|continuous|seed0"]["bound"]


@pytest.mark.parametrize("argv, message", [
    (["--suite", "random", "--cases", "100000000"], "cases: expected an integer in [1, 10000]"),
    (["--suite", "random", "--cases", "0"], "cases: expected an integer in [1, 10000]"),
    (["--max-time", "1e-300"], "max_time: expected at least one sampling period of every case (46.088 µs"),
    (["--seed", "-1"], "seed: expected an integer in [0, "),
])
def test_cases_max_time_and_seed_out_of_range_are_errors(tmp_path, capsys, argv, message):
    """--cases 100000000 had no cap (a MemoryError; the leaderboard's MAX_CASES is the cap now),
    --max-time 1e-300 ran one-step cases, a negative --seed failed every case's reset."""
    out = tmp_path / "o"
    assert main([*QUICK, "--policy", "zero", "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("kwargs, error, message", [
    ({"envs": "DoubleIntegrator"}, TypeError, "envs: expected a list of env names, got str 'DoubleIntegrator'"),
    ({"actuations": "finite"}, TypeError, "actuations: expected a list of actuations, got str 'finite'"),
    ({"seed": -1}, ValueError, "seed: expected an integer in [0, "),
    ({"seed": 1.5}, TypeError, "seed: expected an integer in [0, "),
    ({"seed": "1"}, TypeError, "seed: expected an integer in [0, "),
    ({"max_time": True}, ValueError, "max_time: expected a positive number of seconds, got True"),
    ({"n_random": 10 ** 9}, ValueError, "n_random: expected an integer in [1, 10000]"),   # filled the memory
])
def test_cases_refuses_a_single_name_a_bad_seed_or_a_bool_max_time(kwargs, error, message):
    """envs="DoubleIntegrator" was read letter by letter ("--env: unknown 'D'"), actuations="finite"
    likewise ("got 'f'"); a seed of -1 or 1.5 made cases whose reset fails ("seed1.5"), "1" a bare
    TypeError of str + int; max_time=True was 1 s; n_random=10**9 had no cap."""
    with pytest.raises(error) as e:
        cases("random", **{"envs": ["DoubleIntegrator"], "n_random": 2, **kwargs})
    assert message in str(e.value)


def test_episode_functions_refuse_what_is_not_a_case_a_mode_or_a_policy():
    """case_bound(case, "bogus") returned the closed forms labelled mode "bogus" (and cached them);
    a non-Case was an AttributeError, as was run_policy with an object without predict; a Case of
    a NaN duration failed in int(), a negative one ran one step as "ok"."""
    import dataclasses

    from benchmarks.episode import case_bound, run_policy
    from benchmarks.scenarios import Case

    c = cases("thesis", ["DoubleIntegrator"], ["continuous"], max_time=MAX_TIME)[0]
    with pytest.raises(ValueError, match="mode: expected one of"):
        case_bound(c, "bogus")
    with pytest.raises(TypeError, match="case: expected a benchmarks.scenarios.Case"):
        case_bound("qtoc/DoubleIntegrator-v0|continuous|step")
    with pytest.raises(TypeError, match="case: expected a benchmarks.scenarios.Case"):
        run_case("qtoc/DoubleIntegrator-v0|continuous|step", "sqtoc")
    with pytest.raises(TypeError, match="policy: expected an object with predict"):
        run_policy(c, object())
    for duration in (math.nan, -1.0, 0.0):
        with pytest.raises(ValueError, match="duration"):
            dataclasses.replace(c, duration=duration)


def test_an_unregistered_controller_name_is_an_error_row_not_n_a():
    """run_case(case, "sqtoc_") (a typo) was "n/a" on every case, as a controller that does not fit."""
    c = cases("thesis", ["DoubleIntegrator"], ["continuous"], max_time=MAX_TIME)[0]
    row = run_case(c, "sqtoc_")
    assert row["status"] == "error" and "'sqtoc_': not a registered controller" in row["error"]
    assert run_case(c, "fs_cost")["status"] == "n/a"              # registered, for finite actuation only


def test_cases_with_the_thesis_suite_is_a_usage_error(tmp_path, capsys):
    """--cases with the thesis suite was ignored."""
    with pytest.raises(SystemExit) as e:
        main([*QUICK, "--cases", "3", "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "--cases: only the random suite" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cases: the thesis suite's cases are its scenarios"):
        run_suite("thesis", envs=["DoubleIntegrator"], n_cases=3, out=tmp_path / "o", plots=False)
    assert not (tmp_path / "o").exists()


def test_repeated_envs_actuations_and_policies_run_once(tmp_path, capsys):
    """--env PMSMTorque PMSMTorque-v0 --actuation continuous continuous reported 4 cases for one
    (run side by side with --jobs 2)."""
    out = tmp_path / "o"
    assert main(["--env", "DoubleIntegrator", "DoubleIntegrator-v0", "--actuation", "continuous", "continuous",
                 "--policy", "zero", "zero", "--max-time", str(MAX_TIME), "--jobs", "2", "--no-plots",
                 "--out", str(out)]) == 0
    assert "thesis: 1 cases, 1 policy runs to do" in capsys.readouterr().err
    assert list(_rows(out)) == ["qtoc/DoubleIntegrator-v0|continuous|step|zero"]
