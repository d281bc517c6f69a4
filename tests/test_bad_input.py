"""Bad input: clear errors naming the argument, projection instead of errors where documented,
and a numerical blow-up that ends the episode without a NaN in the observation."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs.physics import params as P

SQRT3 = math.sqrt(3.0)


def _env(eid="qtoc/PMSMSpeed-v0", **kw):
    env = gym.make(eid, **kw)
    env.reset(seed=0, options={"scenario": "step"})
    return env


# ----------------------------------------------------------------------------- actions
FINITE_BAD = [np.array([1, 2]), [0, 1, 2], np.nan, np.inf, -np.inf, 8, -1, 2.5, np.float64(1.5), "3", None,
              np.array([[1, 2]])]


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
            np.array([1.5, 0.0]), np.array([0.0, -1.01]), "ab", None]


@pytest.mark.parametrize("action", CONT_BAD, ids=repr)
def test_continuous_drive_rejects_actions_outside_the_box(action):
    env = _env(actuation="continuous")
    with pytest.raises(ValueError, match=r"action: expected"):
        env.step(action)


@pytest.mark.parametrize("action", [np.zeros(2), np.array([np.nan]), np.array([2.0]), np.array([-1.5])], ids=repr)
def test_continuous_abstract_rejects_actions_outside_the_box(action):
    env = _env("qtoc/TripleIntegrator-v0", actuation="continuous")
    with pytest.raises(ValueError, match=r"action: expected"):
        env.step(action)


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
    ("sampling_time", -1.0), ("sampling_time", 0.0), ("sampling_time", float("nan")), ("sampling_time", "fast"),
    ("v_dc", float("nan")), ("v_dc", -565.0), ("v_dc", float("inf")), ("delay", 2), ("delay", True),
    ("substeps", 0), ("substeps", 1.5), ("current_noise", -0.1), ("friction", -0.8), ("load_torque", float("nan")),
    ("load_step", (1e-3,)), ("load_step", (-1.0, 2.0)), ("limit_penalty", -1.0), ("render_mode", "ansi"),
]


@pytest.mark.parametrize("name,value", BAD_ARGS, ids=lambda v: repr(v))
@pytest.mark.filterwarnings("ignore:.*render_mode:UserWarning")
def test_bad_make_values_name_the_argument(name, value):
    with pytest.raises(ValueError, match=name.split("_")[0]):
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
    ({"state": {"omega": float("nan")}}, "omega"), ({"state": [1.0, 2.0]}, "state"),
    ({"reference": {"theta": 1.0}}, "theta"), ({"reference": {"omega": "fast"}}, "omega"),
    ({"load": {"T_load": 1.0}}, "T_load"), ({"load": {"T_l": 100.0}}, "load"),
    ({"state": {"i_alpha": 50.0}}, "i_mag"), ({"reference": {"omega": 1e5}}, "omega"),
]


@pytest.mark.parametrize("options,key", BAD_OPTIONS, ids=lambda v: repr(v))
def test_bad_reset_options_name_the_key(options, key):
    env = gym.make("qtoc/PMSMSpeed-v0")
    with pytest.raises(ValueError, match=key):
        env.reset(seed=0, options=options)


def test_reset_options_must_be_a_dict():
    with pytest.raises(ValueError, match="options"):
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
    ("qtoc/DoubleIntegrator-v0", 2, dict(sampling_time=1e300, substeps=1)),
    ("qtoc/PMSMSpeed-v0", 1, dict(sampling_time=1e200, substeps=1)),
    ("qtoc/IMSpeed-v0", np.array([1.0, 0.0]), dict(sampling_time=1e200, actuation="continuous")),
    ("qtoc/AbstractTwoMass-v0", 2, dict(sampling_time=1e250, substeps=1)),
])
def test_numerical_blowup_terminates_without_nan(eid, action, kw):
    env = gym.make(eid, **kw)
    env.reset(seed=0, options={"scenario": "step"})
    for _ in range(5):
        obs, r, term, trunc, info = env.step(action)
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert math.isfinite(r)
        if term:
            break
    assert term and info["numerical_blowup"] is True
