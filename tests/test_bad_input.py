"""Bad input: clear errors naming the argument, projection instead of errors where documented,
and a numerical blow-up that ends the episode without a NaN in the observation."""
from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest

import qtoc_envs
from qtoc_envs.physics import params as P

SQRT3 = math.sqrt(3.0)


def _env(eid="qtoc/PMSMSpeed-v0", **kw):
    env = gym.make(eid, **kw)
    env.reset(seed=0, options={"scenario": "step"})
    return env


# ----------------------------------------------------------------------------- actions
FINITE_BAD = [np.array([1, 2]), [0, 1, 2], np.nan, np.inf, -np.inf, 8, -1, 2.5, np.float64(1.5), "3", None,
              np.array([[1, 2]]), np.array([3]), [3], np.array([[3]])]


@pytest.mark.parametrize("action", FINITE_BAD, ids=repr)
def test_finite_drive_rejects_actions_outside_discrete8(action):
    env = _env()
    with pytest.raises(ValueError, match=r"action: expected .*\[0, 8\)"):
        env.step(action)


@pytest.mark.parametrize("action", [3, -1, 1.5, np.nan, np.array([0, 1])], ids=repr)
def test_finite_abstract_rejects_actions_outside_discrete3(action):
    env = _env("qtoc/DoubleIntegrator-v0")
    with pytest.raises(ValueError, match=r"action: expected .*\[0, 3\)"):
        env.step(action)


CONT_BAD = [np.zeros(3), np.zeros(1), np.zeros((2, 2)), np.array([np.nan, 0.0]), np.array([0.0, np.inf]),
            np.array([1.5, 0.0]), np.array([0.0, -1.01]), "ab", None, np.zeros((1, 2)), np.zeros((2, 1)), [[0.1, 0.2]]]


@pytest.mark.parametrize("action", CONT_BAD, ids=repr)
def test_continuous_drive_rejects_actions_outside_the_box(action):
    env = _env(actuation="continuous")
    with pytest.raises(ValueError, match=r"action: expected"):
        env.step(action)


@pytest.mark.parametrize("action", [np.zeros(2), np.array([np.nan]), np.array([2.0]), np.array([-1.5]), 0.5,
                                    np.float64(0.5), np.zeros((1, 1))], ids=repr)
def test_continuous_abstract_rejects_actions_outside_the_box(action):
    env = _env("qtoc/TripleIntegrator-v0", actuation="continuous")
    with pytest.raises(ValueError, match=r"action: expected"):
        env.step(action)


def test_an_action_of_the_right_size_but_another_shape_is_rejected():
    """Actions were read by their number of elements: a (3, 1) batch for three switching
    states, a (1, 2) voltage for the scalar env, and a transposed (2, 3) batch for three
    sub-envs' (3, 2) voltages were taken (the last one scrambled across sub-envs)."""
    vec = gym.make_vec("qtoc/PMSMTorque-v0", num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected 3 integer\(s\) of shape \(3,\) in \[0, 8\), got shape \(3, 1\)"):
        vec.step(np.zeros((3, 1), np.int64))
    with pytest.raises(ValueError, match="got shape"):
        vec.step(3)                                  # an int is the scalar env's action
    vec.step(np.array([0, 3, 7]))
    vc = gym.make_vec("qtoc/PMSMTorque-v0", num_envs=3, vectorization_mode="vector_entry_point",
                      actuation="continuous")
    vc.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected shape \(2,\) per env, i.e. \(3, 2\), got \(2, 3\)"):
        vc.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"got \(6,\)"):
        vc.step(np.zeros(6))
    vc.step(np.zeros((3, 2)))
    env = _env(actuation="continuous")
    with pytest.raises(ValueError, match=r"action: expected shape \(2,\), got \(1, 2\)"):
        env.step(np.zeros((1, 2)))
    env.step(np.zeros(2))
    env = _env()
    with pytest.raises(ValueError, match=r"action: expected one integer in \[0, 8\), got shape \(1,\)"):
        env.step(np.array([3]))
    env.step(np.array(3))
    env.step(np.int32(3))


def test_rejected_action_leaves_the_episode_untouched():
    env, ref = _env(), _env()
    with pytest.raises(ValueError):
        env.step(9)
    a = env.step(3)
    b = ref.step(3)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[4]["state"] == b[4]["state"]


@pytest.mark.parametrize("action", [np.array([1.0, 1.0]), np.array([-1.0, 0.2]), np.array([0.0, 1.0]),
                                    np.array([1.0, 0.0], dtype=np.float32)], ids=repr)
def test_box_action_outside_the_hexagon_is_projected(action):
    """Inside [−1, 1]² but outside the hexagon: applied on the hexagon boundary along its ray."""
    env = _env(actuation="continuous")
    _, _, _, _, info = env.step(action)
    v = np.array([info["v_alpha"], info["v_beta"]])
    v_ref = np.asarray(action, float) * 2 * 565.0 / 3
    # on the boundary: the largest projection onto the six edge normals is the apothem v_dc/√3
    normals = np.array([[math.cos(math.radians(30 + 60 * j)), math.sin(math.radians(30 + 60 * j))]
                        for j in range(6)])
    assert math.isclose(np.max(normals @ v), 565.0 / SQRT3, rel_tol=1e-9)
    assert abs(v_ref[0] * v[1] - v_ref[1] * v[0]) < 1e-6 * np.dot(v_ref, v_ref) and np.dot(v, v_ref) > 0


def test_box_action_inside_the_hexagon_is_applied_exactly():
    env = _env(actuation="continuous")
    _, _, _, _, info = env.step(np.array([0.3, -0.4], dtype=np.float32))
    np.testing.assert_allclose([info["v_alpha"], info["v_beta"]],
                               np.array([0.3, -0.4], dtype=np.float32).astype(float) * 2 * 565.0 / 3, rtol=1e-9)


# ----------------------------------------------------------------------------- gym.make arguments
def test_unknown_make_kwarg_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="torque_ripple"):
        gym.make("qtoc/PMSMSpeed-v0", torque_ripple=3)


BAD_ARGS = [
    ("actuation", "foo"), ("observation", "partial"), ("reward", "energy"), ("pwm", "triangle"),
    ("sampling_time", -1.0), ("sampling_time", 0.0), ("sampling_time", float("nan")),
    ("v_dc", float("nan")), ("v_dc", -565.0), ("v_dc", float("inf")), ("delay", 2),
    ("substeps", 0), ("current_noise", -0.1), ("friction", -0.8), ("load_torque", float("nan")),
    ("load_step", (-1.0, 2.0)), ("limit_penalty", -1.0), ("render_mode", "ansi"),
]
#: A value of the wrong type: a TypeError (see qtoc_envs.checks).
BAD_ARG_TYPES = [
    ("sampling_time", "fast"), ("delay", True), ("substeps", 1.5), ("load_step", (1e-3,)),
    ("v_dc", True), ("v_dc", "565"), ("v_dc", 565 + 0j), ("v_dc", np.array([565.0])), ("v_dc", None),
    ("substeps", np.bool_(True)), ("actuation", None), ("reward", ["time"]),
]


@pytest.mark.parametrize("name,value", BAD_ARGS, ids=lambda v: repr(v))
@pytest.mark.filterwarnings("ignore:.*render_mode:UserWarning")
def test_bad_make_values_name_the_argument(name, value):
    with pytest.raises(ValueError, match=name.split("_")[0]):
        gym.make("qtoc/PMSMSpeed-v0", **{name: value})


@pytest.mark.parametrize("name,value", BAD_ARG_TYPES, ids=lambda v: repr(v))
def test_make_values_of_the_wrong_type_are_type_errors_naming_the_argument(name, value):
    with pytest.raises(TypeError, match=f"^{name}: expected"):
        gym.make("qtoc/PMSMSpeed-v0", **{name: value})


@pytest.mark.parametrize("kw,name", [({"pwm": "switched"}, "pwm"), ({"current_noise": 0.1}, "current_noise"),
                                     ({"observation": "measured", "eid": "qtoc/DoubleIntegrator-v0"}, "observation"),
                                     ({"friction": 0.8, "eid": "qtoc/TripleIntegrator-v0"}, "friction"),
                                     ({"load_torque": 1.0, "eid": "qtoc/PMSMTorque-v0"}, "load")])
def test_inconsistent_make_arguments(kw, name):
    kw = dict(kw)
    eid = kw.pop("eid", "qtoc/PMSMSpeed-v0")
    with pytest.raises(ValueError, match=name):
        gym.make(eid, **kw)


# ----------------------------------------------------------------------------- reset options
BAD_OPTIONS = [
    ({"scenari": "step"}, "scenari"), ({"scenario": "stepp"}, "stepp"), ({"state": {"speed": 1.0}}, "speed"),
    ({"state": {"omega": float("nan")}}, "omega"),
    ({"reference": {"theta": 1.0}}, "theta"),
    ({"load": {"T_load": 1.0}}, "T_load"), ({"load": {"T_l": 100.0}}, "load"),
    ({"state": {"i_alpha": 50.0}}, "i_mag"), ({"reference": {"omega": 1e5}}, "omega"),
]


@pytest.mark.parametrize("options,key", BAD_OPTIONS, ids=lambda v: repr(v))
def test_bad_reset_options_name_the_key(options, key):
    env = gym.make("qtoc/PMSMSpeed-v0")
    with pytest.raises(ValueError, match=key):
        env.reset(seed=0, options=options)


BAD_OPTION_TYPES = [
    ({"state": [1.0, 2.0]}, "state"), ({"reference": {"omega": "fast"}}, "omega"),
    ({"reference": {"omega": True}}, "omega"), ({"load": {"T_l": 1 + 1j}}, "T_l"),
]


@pytest.mark.parametrize("options,key", BAD_OPTION_TYPES, ids=lambda v: repr(v))
def test_reset_options_of_the_wrong_type_are_type_errors_naming_the_key(options, key):
    env = gym.make("qtoc/PMSMSpeed-v0")
    with pytest.raises(TypeError, match=key):
        env.reset(seed=0, options=options)


def test_reset_options_must_be_a_dict():
    with pytest.raises(TypeError, match="options"):
        gym.make("qtoc/PMSMSpeed-v0").reset(options=["step"])


def test_abstract_two_mass_rejects_a_state_off_its_invariant():
    with pytest.raises(ValueError, match="x1"):
        gym.make("qtoc/AbstractTwoMass-v0").reset(options={"state": {"x0": 1.0, "x1": 5.0, "x3": 0.0}})


# ----------------------------------------------------------------------------- parameters
BAD_PARAMS = [
    (P.PMSMParams, "r_s", 0.0), (P.PMSMParams, "r_s", -2.2), (P.PMSMParams, "L_d", 0.0), (P.PMSMParams, "L_q", -1e-3),
    (P.PMSMParams, "J_m", 0.0), (P.PMSMParams, "psi_m", float("nan")), (P.PMSMParams, "i_max", 0.0),
    (P.PMSMParams, "v_dc", -1.0), (P.PMSMParams, "p", 0),
    (P.IMParams, "r_r", 0.0), (P.IMParams, "L_s", -0.3), (P.IMParams, "L_m", 0.4), (P.IMParams, "L_m", 0.3248),
    (P.IMParams, "J_m", float("nan")), (P.IMParams, "i_max", -10.0),
    (P.TwoMassParams, "c", 0.0), (P.TwoMassParams, "J_l", -1.0), (P.TwoMassParams, "J_m", float("nan")),
]


@pytest.mark.parametrize("cls,field,value", BAD_PARAMS, ids=lambda v: repr(v) if not isinstance(v, type) else v.__name__)
def test_invalid_drive_parameters_name_the_field(cls, field, value):
    with pytest.raises(ValueError, match=field):
        cls(**{field: value})


ABSTRACT_OK = {
    P.DIParams: dict(tau0=0.01, tau1=0.003, u_max=300.0, x0_max=9.58),
    P.TIParams: dict(tau0=0.01, tau1=0.003, tau2=1.0, u_max=300.0, x0_max=9.58, x1_max=750.0),
    P.AbstractTwoMassParams: dict(tau0=0.01, omega_c=330.0, k_u=250.0, k_d=340.0, tau3=0.0115, u_max=290.0,
                                  x0_max=10.24),
}


@pytest.mark.parametrize("cls", list(ABSTRACT_OK), ids=lambda c: c.__name__)
def test_invalid_abstract_parameters_name_the_field(cls):
    good = ABSTRACT_OK[cls]
    cls(**good)
    for field in good:
        for value in (0.0, -1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match=field):
                cls(**dict(good, **{field: value}))


def test_u_max_rejects_unknown_actuation():
    with pytest.raises(ValueError, match="actuation"):
        P.u_max(565.0, "hybrid")


# ----------------------------------------------------------------------------- numerical blow-up
@pytest.mark.parametrize("eid,action,kw", [
    ("qtoc/DoubleIntegrator-v0", 2, {}),
    ("qtoc/PMSMSpeed-v0", 1, {}),
    ("qtoc/IMSpeed-v0", np.array([1.0, 0.0]), dict(actuation="continuous")),
    ("qtoc/AbstractTwoMass-v0", 2, {}),
])
def test_numerical_blowup_terminates_without_nan(eid, action, kw):
    """The blow-up guard of the kernel: validated arguments and starts cannot overflow the RK4
    step (sampling_time ≤ 1 ms, states within their trip limits), so the state that does is
    written into the batch here."""
    env = gym.make(eid, **kw)
    env.reset(seed=0, options={"scenario": "step"})
    env.unwrapped._batch.x[0] = 1e308
    with np.errstate(over="ignore", invalid="ignore"):
        obs, r, term, trunc, info = env.step(action)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert math.isfinite(r)
    assert all(math.isfinite(v) for v in info["state"].values())
    assert term and info["numerical_blowup"] is True


# ----------------------------------------------------------------------------- issue 12, env inputs
# Each B-item's reproduction from the issue, then the documented neighbours.
def test_b1_huge_ints_are_value_errors_naming_the_argument():
    with pytest.raises(ValueError, match="^v_dc: expected a finite number"):
        gym.make("qtoc/PMSMSpeed-v0", v_dc=2 ** 1100)
    env = _env()
    with pytest.raises(ValueError, match="^action: expected integer"):
        env.step(2 ** 1100)
    for options, name in [({"state": {"omega": 2 ** 1100}}, r"state\['omega'\]"),
                          ({"reference": {"omega": -2 ** 1100}}, r"reference\['omega'\]"),
                          ({"load": {"T_l": 2 ** 1100}}, r"load\['T_l'\]")]:
        with pytest.raises(ValueError, match=f"^{name}: expected a finite number"):
            env.reset(options=options)
    cont = _env(actuation="continuous")
    with pytest.raises(ValueError, match="^action"):
        cont.step(np.array([2 ** 1100, 0], dtype=object))
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="^action"):
        venv.step(np.array([2 ** 1100, 1], dtype=object))
    with pytest.raises(ValueError, match="^num_envs"):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2 ** 1100)


@pytest.mark.parametrize("v_dc", [1e-200, 1e200, 0.99, 1.0001e4])
def test_b2_b3_v_dc_outside_its_range_is_rejected_at_construction(v_dc):
    with pytest.raises(ValueError, match=r"^v_dc: expected a number in \[1, 10000\]"):
        gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", v_dc=v_dc)


@pytest.mark.parametrize("eid", ["qtoc/PMSMSpeed-v0", "qtoc/IMSpeed-v0", "qtoc/TwoMassTorsion-v0"])
@pytest.mark.parametrize("v_dc", [1.0, 1e4])
@pytest.mark.parametrize("pwm", ["average", "switched"])
def test_b2_b3_v_dc_at_its_range_ends_gives_finite_inputs(eid, v_dc, pwm):
    """B2 (v_dc = 1e-200 divided by zero in the SVM) and B3 (v_dc = 1e200: NaN v_alpha, v_beta and
    duty cycles): at the ends of the accepted range every reported input is finite."""
    env = gym.make(eid, actuation="continuous", v_dc=v_dc, pwm=pwm)
    env.reset(seed=0)
    for action in ([0.3, 0.2], [1.0, 1.0], [-1.0, 0.0], [0.0, 0.0]):
        obs, r, term, trunc, info = env.step(np.array(action))
        values = [info["v_alpha"], info["v_beta"], r, *info["duty_cycles"], *obs, *info["state"].values()]
        assert all(math.isfinite(v) for v in values), info
        assert np.all((info["duty_cycles"] >= 0) & (info["duty_cycles"] <= 1))
        if term:
            env.reset()


#: Parameter fields that ``params`` does not set (the env's arguments and the task's limits).
_NOT_PARAMS = ("p", "v_dc", "i_max", "u_max", "x0_max", "x1_max")


def _param_fields(env_id: str) -> list[str]:
    """The real-valued fields ``params`` sets in the env's plant parameters (the two-mass drive's
    mechanics; its ``motor`` is a PMSMParams of its own)."""
    import dataclasses

    params = gym.make(env_id).unwrapped.core.params
    return [f.name for f in dataclasses.fields(params)
            if f.name not in _NOT_PARAMS and not dataclasses.is_dataclass(getattr(params, f.name))]


def test_b7_with_params_range_only_its_draws_count_for_the_random_starts():
    """The nominal ``params`` were checked too, though with ``params_range`` every episode draws
    its plant from the range (whose factors need not bracket 1): L_m = 0.029 H (its magnetising
    current beyond 20 A) with factors 1.2 … 1.3 (every draw valid) was refused."""
    env = gym.make("qtoc/IMSpeed-v0", params={"L_m": 0.029}, params_range={"L_m": (1.2, 1.3)})
    for seed in range(5):
        env.reset(seed=seed)
    with pytest.raises(ValueError, match="^params: some random starts"):
        gym.make("qtoc/IMSpeed-v0", params={"L_m": 0.029})
    with pytest.raises(ValueError, match="^params_range: some random starts"):
        gym.make("qtoc/IMSpeed-v0", params={"L_m": 0.029}, params_range={"L_m": (0.9, 1.3)})


@pytest.mark.parametrize("eid", qtoc_envs.ENV_IDS)
def test_plant_parameters_beyond_float64s_reach_are_value_errors_naming_them(eid):
    """``params={"psi_m": 2.26e299}`` (from 1e160 on: ψ_m² is inf in the top-speed figure of the
    voltage check), ``L_s``/``L_r`` = 1e160 or ``L_m`` = 1e-160 were OverflowErrors at construction;
    ``params_range`` factors of 1e308 or 1e-300 likewise reached the physics. Every parameter
    now has a magnitude in ``checks.PARAM_MAGNITUDE_RANGE`` (1e-12 … 1e12, SI) or is refused by
    name, a model's (``baselines.make(..., model=)``) as the plant's."""
    import baselines

    lo, hi = qtoc_envs.checks.PARAM_MAGNITUDE_RANGE
    for name in _param_fields(eid):
        for value in (hi * 10, lo / 10, 2.26e299, 1e-300):
            with pytest.raises(ValueError, match=rf"^params\['{name}'\]: expected a magnitude in 1e-12 … 1e\+12"):
                gym.make(eid, params={name: value})
    env = gym.make(eid)
    name = _param_fields(eid)[0]
    with pytest.raises(ValueError, match=rf"^params_range\['{name}'\]: expected a"):
        gym.make(eid, params_range={name: (1e-300, 1.0)})
    controller = next(n for n in baselines.available(env) if n not in ("zero", "random"))
    with pytest.raises(ValueError, match=rf"^model\['{name}'\]: expected a magnitude"):
        baselines.make(controller, env, model={name: hi * 10})


@pytest.mark.parametrize("eid,name", [("qtoc/PMSMSpeed-v0", "psi_m"), ("qtoc/IMFlux-v0", "L_s"),
                                      ("qtoc/IMSpeed-v0", "L_m"), ("qtoc/TwoMassTorsion-v0", "c")])
@pytest.mark.parametrize("end", [0, 1])
def test_plant_parameters_at_the_magnitude_range_ends_build_or_are_refused_by_name(eid, name, end):
    """At 1e-12 and 1e12 a parameter builds a plant that steps with finite observations and
    rewards, or is refused by name (e.g. the random starts beyond a trip limit), never another
    exception."""
    value = qtoc_envs.checks.PARAM_MAGNITUDE_RANGE[end]
    try:
        env = gym.make(eid, params={name: value})
    except ValueError as exc:
        assert str(exc).startswith(("params", "substeps")), exc
        return
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        if term or trunc:
            obs, _ = env.reset()


@pytest.mark.parametrize("substeps", [10 ** 7, 2 ** 62, 1001])
def test_b4_substeps_beyond_the_bound_are_rejected(substeps):
    with pytest.raises(ValueError, match=r"^substeps: expected an integer in \[1, 1000\]"):
        gym.make("qtoc/PMSMSpeed-v0", substeps=substeps)


def test_b4_substeps_at_the_bound_runs():
    env = _env(substeps=1000)
    obs, r, *_ = env.step(3)
    assert np.all(np.isfinite(obs)) and math.isfinite(r)


@pytest.mark.parametrize("sampling_time", [0.99e-6, 1.01e-3, 1e200])
def test_sampling_time_outside_its_range_is_rejected(sampling_time):
    with pytest.raises(ValueError, match=r"^sampling_time: expected a number in \[1e-06, 0.001\]"):
        gym.make("qtoc/PMSMSpeed-v0", sampling_time=sampling_time)


@pytest.mark.parametrize("eid", qtoc_envs.ENV_IDS)
@pytest.mark.parametrize("h", [1e-6, 1e-3])
def test_sampling_time_at_its_range_ends_runs_finite(eid, h):
    """The largest period with one RK4 step: a trip ends the episode before anything overflows."""
    env = gym.make(eid, sampling_time=h, substeps=1)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(50):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and math.isfinite(r) and not info["numerical_blowup"]
        if term or trunc:
            env.reset()


def _batch_bytes(env) -> list[bytes]:
    return [v.tobytes() for v in env.unwrapped._batch.__dict__.values()]


FAILING_RESETS = [dict(options={"state": {"omega": 1e6}}), dict(options={"reference": {"omega": 1e5}}),
                  dict(seed=5, options={"state": {"omega": 1e6}}), dict(seed=-1), dict(seed=1.5),
                  dict(options={"scenario": ["step"]}), dict(options={"load": {"T_l": 100.0}})]


def test_b5_a_failed_reset_leaves_the_scalar_env_as_it_was():
    """After the failed resets the env steps on from its pre-reset state with its band and the
    generator's stream: bit-equal to an env that never saw them, through its next reset too."""
    env, ref = _env(), _env()
    for a in (3, 5, 1):
        env.step(a)
        ref.step(a)
    before = _batch_bytes(env)
    for kw in FAILING_RESETS:
        with pytest.raises((ValueError, TypeError)):
            env.reset(**kw)
        assert _batch_bytes(env) == before, kw
    for a in (2, 6, 0):
        got, want = env.step(a), ref.step(a)
        assert np.array_equal(got[0], want[0]) and got[1] == want[1] and got[4] == want[4]
        assert got[4]["state"]["omega"] < 1e3
    got, want = env.reset(), ref.reset()             # no seed: the stream goes on unchanged
    assert np.array_equal(got[0], want[0]) and got[1] == want[1]


def test_b5_a_failed_first_reset_leaves_the_generator_unset():
    env = gym.make("qtoc/PMSMSpeed-v0", disable_env_checker=True).unwrapped
    with pytest.raises(ValueError, match="omega"):
        env.reset(seed=3, options={"state": {"omega": 1e6}})
    assert env._np_random is None and env._np_random_seed is None


def test_b5_a_failed_reset_leaves_the_vector_env_as_it_was():
    venv, ref = (gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=3) for _ in range(2))
    for v in (venv, ref):
        v.reset(seed=0)
        v.step(np.array([3, 5, 1]))
    before = _batch_bytes(venv)
    mask = np.array([True, False, True])
    for kw in FAILING_RESETS + [dict(seed=[1, 2, -3]), dict(seed=[1, 2]),
                                dict(seed=7, options={"reset_mask": mask, "state": {"omega": 1e6}}),
                                dict(options=["step"])]:
        with pytest.raises((ValueError, TypeError)):
            venv.reset(**kw)
        assert _batch_bytes(venv) == before, kw
    for a in ([2, 6, 0], [1, 1, 1]):
        got, want = venv.step(np.array(a)), ref.step(np.array(a))
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))
    got, want = venv.reset(options={"reset_mask": mask}), ref.reset(options={"reset_mask": mask})
    assert np.array_equal(got[0], want[0])


def test_b6_errors_name_the_argument():
    with pytest.raises(TypeError, match=r"^delay: expected an integer in \[0, 1\]"):
        gym.make("qtoc/PMSMSpeed-v0", delay=np.array([0, 1]))
    with pytest.raises(TypeError, match="^scenario: expected a scenario name"):
        gym.make("qtoc/PMSMSpeed-v0").reset(options={"scenario": ["step"]})
    with pytest.raises(TypeError, match=r"^delay: expected an integer in \[0, 1\]"):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, delay=np.array([1]))
    assert gym.make("qtoc/PMSMSpeed-v0", delay=np.int64(1)).unwrapped.core.delay == 1


@pytest.mark.parametrize("kw,name", [(dict(load_torque=100.0), "load_torque"), (dict(friction=100.0), "friction"),
                                     (dict(load_step=(0.1, 100.0)), "load_step"),
                                     (dict(load_torque=9.0, friction=0.8), "load_torque + friction"),
                                     (dict(load_torque=5.0, load_step=(0.1, 5.0)), "load_step")])
def test_b7_loads_beyond_the_load_bound_are_rejected_at_construction(kw, name):
    with pytest.raises(ValueError, match=f"^{re.escape(name)}: .* exceeds the load observation's bound ±9.58"):
        gym.make("qtoc/PMSMSpeed-v0", **kw)
    with pytest.raises(ValueError, match=f"^{re.escape(name)}: "):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, **kw)


def test_b7_loads_within_the_bound_reset_every_time():
    env = gym.make("qtoc/PMSMSpeed-v0", load_torque=4.0, friction=0.8, load_step=(1e-3, -8.0))
    for seed in range(20):
        env.reset(seed=seed, options={"scenario": "step"})
        env.reset(seed=seed)


@pytest.mark.parametrize("eid", [t.id for t in qtoc_envs.TASKS.values() if t.random_load > 0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_b7_the_random_starts_loads_count_at_construction(eid, sign):
    """The random starts draw loads up to ±Task.random_load, offset by load_torque: an env whose
    load_torque left them room for only some draws was made, and then its default reset failed
    on about half the seeds, naming load (found by test_input_properties: PMSMPosition,
    load_torque = −9.01). Now it is refused at construction; within the room every seed resets."""
    task = qtoc_envs.TASKS[eid]
    core = gym.make(eid).unwrapped.core
    room = core._load_limit - task.random_load
    with pytest.raises(ValueError, match=r"^load_torque: .*the random starts' largest .* exceeds the load observation"):
        gym.make(eid, load_torque=sign * room * 1.001)
    env = gym.make(eid, load_torque=sign * room * 0.999)
    for seed in range(100):
        env.reset(seed=seed)


@pytest.mark.parametrize("eid, name, factor, inside, limit", [
    ("qtoc/AbstractTwoMass-v0", "tau3", 4.0, 2.9, "x0"),   # σ = 5.48: x_0^ss = σ x_3 reaches 27.4 > 20.48
    ("qtoc/AbstractTwoMass-v0", "k_u", 0.2, 0.35, "x0"),
    ("qtoc/IMSpeed-v0", "L_m", 0.07, 0.15, "i_mag"),      # magnetised to 0.6 Wb: i_d = ψ/L_m = 27 A > 20 A
])
@pytest.mark.filterwarnings("ignore:v_dc = 565 V")        # the IM with L_m × 0.15 needs more than û
def test_b7_the_random_starts_on_the_params_count_at_construction(eid, name, factor, inside, limit):
    """The random starts depend on the plant (AbstractTwoMass starts in the steady state (10.14)
    at x_3 ~ U(±5), x_0 = σ x_3; IMSpeed magnetised to 0.6 Wb): an env whose ``params`` put some
    of them beyond a trip limit was made, and then its default reset failed on some seeds with
    "state: x0 = 24.3 is beyond its trip limit" (AbstractTwoMass, tau3 × 4: 20 of 100 seeds; no
    state was given), and the vector env's step raised it from an autoreset. Now such params,
    or a params_range with such a corner, are refused at construction, naming the argument;
    parameters just inside reset on every seed."""
    nominal = getattr(gym.make(eid).unwrapped.params, name)
    bad = {name: factor * nominal}
    pattern = rf"^params: .*random starts.*{limit} = .* is beyond its trip limit"
    with pytest.raises(ValueError, match=pattern):
        gym.make(eid, params=bad)
    with pytest.raises(ValueError, match=pattern):
        gym.make_vec(eid, num_envs=2, params=bad)
    low, high = sorted((1.0, factor))
    with pytest.raises(ValueError, match=rf"^params_range: .*random starts.*{limit} = .* is beyond its trip limit"):
        gym.make(eid, params_range={name: (low, high)})
    env = gym.make(eid, params={name: inside * nominal})
    for seed in range(100):
        env.reset(seed=seed)
    venv = gym.make_vec(eid, num_envs=4, params_range={name: tuple(sorted((1.0, inside)))}, max_episode_steps=2)
    venv.reset(seed=0)
    for _ in range(60):
        venv.step(venv.action_space.sample())


@pytest.mark.parametrize("eid", [t.id for t in qtoc_envs.TASKS.values() if t.has_load and not t.is_abstract])
def test_b7_loads_have_one_bound_in_either_observation_mode(eid):
    """The measured observation has no load element, and its loads went unchecked: IMSpeed
    measured with load_torque=1e155 was an OverflowError of the voltage warning, TwoMassTorsion
    measured took T_l = 1e300 at reset (reward −2e294). The full observation's bound holds in both."""
    full = gym.make(eid).unwrapped.core._load_limit
    assert gym.make(eid, observation="measured").unwrapped.core._load_limit == full
    for kw, name in [(dict(load_torque=1e155), "load_torque"), (dict(friction=1e155), "friction"),
                     (dict(load_step=(0.0, 1e155)), "load_step"), (dict(load_torque=2 * full), "load_torque")]:
        with pytest.raises(ValueError, match=f"^{name}: .* exceeds the load observation's bound"):
            gym.make(eid, observation="measured", **kw)
    env = gym.make(eid, observation="measured")
    env.reset(seed=0)
    before = env.unwrapped._batch.copy()
    with pytest.raises(ValueError, match=r"^load: \|T_l\| = 1e\+300 exceeds"):
        env.reset(seed=0, options={"load": {"T_l": 1e300}})
    with pytest.raises(ValueError, match=r"^load: \|T_l\| = .* exceeds"):
        env.reset(seed=0, options={"load": {"step_to": 1.01 * full}})
    np.testing.assert_array_equal(env.unwrapped._batch.x, before.x)


@pytest.mark.parametrize("eid", [t.id for t in qtoc_envs.TASKS.values() if not t.has_load])
def test_a_load_option_on_a_task_without_load_is_refused(eid):
    """PMSMTorque and IMFlux hold their speed: a reset's load was taken, reported in
    info["load"] and had no effect; it is a ValueError as the constructor's load arguments are."""
    env = gym.make(eid)
    for load in ({"T_l": 5.0}, {"step_time": 1e-3, "step_to": 1.0}, {}):
        with pytest.raises(ValueError, match=f"^load: {re.escape(eid)} holds its speed and takes no load"):
            env.reset(seed=0, options={"load": load})


def test_a_load_step_time_is_not_negative():
    env = gym.make("qtoc/PMSMSpeed-v0")
    with pytest.raises(ValueError, match=r"^load\['step_time'\]: expected a number ≥ 0, got -5.0"):
        env.reset(seed=0, options={"load": {"step_time": -5.0, "step_to": 2.0}})
    env.reset(seed=0, options={"load": {"step_time": 0.0, "step_to": 2.0}})
    assert env.unwrapped.scheduled_load_step == (0.0, 2.0)


# ----------------------------------------------------------------------------- lenient inputs, decided
def test_numbers_as_bools_strings_or_complex_are_type_errors():
    for value in (True, "565", 565 + 0j, np.bool_(False)):
        with pytest.raises(TypeError, match="^v_dc: expected a real number"):
            gym.make("qtoc/PMSMSpeed-v0", v_dc=value)
    for value in (np.float32(400.0), np.int64(400), 400):
        assert gym.make("qtoc/PMSMSpeed-v0", v_dc=value).unwrapped.core.v_dc == 400.0


def test_a_bool_is_no_discrete_action():
    """Discrete(8).contains(True) holds in Gymnasium; the env rejects it as it does every bool."""
    env = _env()
    assert env.action_space.contains(True)
    for action in (True, np.bool_(False), np.array([True])):
        with pytest.raises(ValueError, match="^action: expected integer"):
            env.step(action)


@pytest.mark.parametrize("action", [np.array(["0.1", "0.2"]), np.array([True, False]), [True, False],
                                    np.array([0.1 + 0.0j, 0.2]), np.array([0.1, 0.2], dtype=object),
                                    np.ma.masked_array([0.1, 0.2], mask=[True, False]), "0.1"], ids=repr)
def test_non_numeric_box_actions_are_rejected(action):
    env = _env(actuation="continuous")
    before = _batch_bytes(env)
    with pytest.raises(ValueError, match="^action: expected"):
        env.step(action)
    assert _batch_bytes(env) == before


@pytest.mark.parametrize("seed,error", [(-1, ValueError), (True, TypeError), (1.5, TypeError), ("0", TypeError)])
def test_bad_seeds_name_the_seed(seed, error):
    with pytest.raises(error, match="^seed"):
        gym.make("qtoc/PMSMSpeed-v0").reset(seed=seed)
    with pytest.raises(error, match=r"^seed"):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2).reset(seed=seed)
