"""Policy specs of the benchmark: what ``--policy`` accepts, and how each becomes a policy.

* ``NAME``: a reference controller registered in ``baselines`` (``baselines.available(env)``
  lists the names that fit an env, its actuation and observation mode).
* ``module:attr``: any importable object with ``predict(obs, deterministic=True) ->
  (action, state)`` (used as is, ``reset()`` called before each case if it has one), or a
  factory (class or function) called with the env that returns such an object.
* a run folder (``agents.train``'s layout or rl-zoo3's, ``agents.run_folder``), or a ``.zip``
  inside one: the model with its frozen normalisation statistics and env kwargs. It runs on
  the cases of its env id and actuation (n/a on the others); the case's env is built with the
  run's interface kwargs (``command``; ``decision_interval`` K is applied by holding each
  action for K samples), and a run whose observation mode, plant kwargs or spaces do not fit
  the case is refused with a ValueError naming the mismatch.
* ``export:<run folder or .zip inside one>``: the same run deciding through its exported
  forward pass (``agents.export``: the MLP and its normalisation in one compiled call, equal
  to SB3's ``predict`` to 1e-6, at controller speed), saved as ``<model>_export.npz`` beside
  the model.
* ``path/to/model.zip`` or ``algo:path`` (algo one of ppo, a2c, dqn, sac, td3) outside a run
  folder: a bare stable-baselines3 model, on raw observations. Without ``algo:`` the loaders
  are tried in that order. A model runs only on envs whose observation and action spaces
  match its own.
"""
from __future__ import annotations

import importlib
import os
from typing import Any

import numpy as np

import baselines

SB3_ALGOS = ("ppo", "a2c", "dqn", "sac", "td3")
#: Prefix of a run spec that decides through the exported forward pass (``agents.export``).
EXPORT_PREFIX = "export:"
_SB3_CACHE: dict[str, Any] = {}
_RUN_CACHE: dict[str, Any] = {}


def kind(spec: str) -> str:
    """``"registry"``, ``"module"``, ``"run"`` or ``"sb3"``."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--policy: expected a name, module:attr or a model path, got {spec!r}")
    from agents.run_folder import is_run_folder

    if spec.startswith(EXPORT_PREFIX):
        if is_run_folder(spec[len(EXPORT_PREFIX):]):
            return "run"
        raise ValueError(f"--policy {spec!r}: {EXPORT_PREFIX} expects a run folder (or a .zip inside one), "
                         f"found none at {spec[len(EXPORT_PREFIX):]!r}")
    if is_run_folder(spec):
        return "run"
    head, _, tail = spec.partition(":")
    if spec.endswith(".zip") or (tail and head.lower() in SB3_ALGOS) or os.path.isfile(spec):
        return "sb3"
    if tail:
        return "module"
    return "registry"


def _import(spec: str):
    module, _, attr = spec.partition(":")
    try:
        obj = importlib.import_module(module)
    except Exception as exc:          # noqa: BLE001 - ImportError, or what the module raised on import
        raise ValueError(f"--policy {spec!r}: cannot import module {module!r} ({type(exc).__name__}: {exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"--policy {spec!r}: module {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _object(spec: str):
    """What a ``module:attr`` spec names, if it is an object with ``predict`` or a factory f(env)."""
    obj = _import(spec)
    if (hasattr(obj, "predict") and not isinstance(obj, type)) or callable(obj):
        return obj
    raise ValueError(f"--policy {spec!r}: expected an object with predict(obs) or a factory f(env), "
                     f"got {type(obj).__name__}")


def _sb3_model(spec: str):
    if spec in _SB3_CACHE:
        return _SB3_CACHE[spec]
    head, _, tail = spec.partition(":")
    algos = [head.lower()] if tail and head.lower() in SB3_ALGOS else list(SB3_ALGOS)
    path = tail if tail and head.lower() in SB3_ALGOS else spec
    if not os.path.isfile(path) and not os.path.isfile(path + ".zip"):
        raise ValueError(f"--policy {spec!r}: no saved model at {path!r}")
    import stable_baselines3 as sb3

    errors = []
    for algo in algos:
        try:
            model = getattr(sb3, algo.upper()).load(path, device="cpu")
        except Exception as exc:      # noqa: BLE001 - try the next loader
            errors.append(f"{algo}: {type(exc).__name__}: {exc}")
            continue
        _SB3_CACHE[spec] = model
        return model
    raise ValueError(f"--policy {spec!r}: no SB3 loader could read it ({'; '.join(errors)})")


def _run(spec: str):
    """The run loaded from ``spec`` (cached while its folder's files are unchanged); an
    ``export:`` spec's run decides through ``agents.export.exported_run``."""
    from agents.run_folder import load_run

    exported = spec.startswith(EXPORT_PREFIX)
    path = spec[len(EXPORT_PREFIX):] if exported else spec
    folder = path if os.path.isdir(path) else os.path.dirname(path)
    # the export this spec writes beside the model does not count as a change of the run
    stamp = tuple(sorted((e.name, e.stat().st_mtime_ns) for e in os.scandir(folder)
                         if not e.name.endswith(("_export.npz", ".npz.tmp")) and e.is_file()))
    key = (spec, stamp)
    if key not in _RUN_CACHE:
        run = load_run(path)
        if exported:
            from agents.export import exported_run

            run = exported_run(run)
        _RUN_CACHE[key] = run
    return _RUN_CACHE[key]


def check(spec: str) -> None:
    """Load what ``spec`` names, or raise a ValueError naming ``--policy``: an ``export:`` spec
    without a run folder, a module that cannot be imported or lacks the attribute, an attribute
    that is neither an object with ``predict`` nor a factory, a run or an SB3 model that cannot be
    read. A registered name is checked against the cases' envs by the runner (``baselines``)."""
    k = kind(spec)
    if k == "module":
        _object(spec)
    elif k == "sb3":
        _sb3_model(spec)
    elif k == "run":
        try:
            _run(spec)
        except ValueError:
            raise
        except Exception as exc:      # noqa: BLE001 - a run that cannot be read is a usage error
            raise ValueError(f"--policy {spec!r}: cannot load the run ({type(exc).__name__}: {exc})") from None


def env_kwargs(spec: str) -> dict[str, Any]:
    """Extra env kwargs the case's env needs for ``spec`` (a run's interface kwargs; else none)."""
    if kind(spec) != "run":
        return {}
    from agents.run_folder import case_env_kwargs

    return case_env_kwargs(_run(spec))


def run_fits(spec: str, env_id: str, actuation: str) -> bool:
    """Whether a run spec was trained on ``env_id`` with ``actuation`` (other specs: True)."""
    if kind(spec) != "run":
        return True
    r = _run(spec)
    return r.env_id == env_id and r.env_kwargs.get("actuation", "finite") == actuation


def spaces_match(model, env) -> bool:
    """The model's observation and action spaces equal the env's (shape, type, size)."""
    mo, eo = model.observation_space, env.observation_space
    ma, ea = model.action_space, env.action_space
    if type(mo) is not type(eo) or mo.shape != eo.shape:
        return False
    if type(ma) is not type(ea):
        return False
    return getattr(ma, "n", None) == getattr(ea, "n", None) and ma.shape == ea.shape


def applicable(spec: str, env) -> bool:
    """Whether the spec should run on ``env`` (registry names: ``baselines.available``)."""
    k = kind(spec)
    if k == "registry":
        return spec in baselines.available(env)
    if k == "run":
        u = env.unwrapped
        return run_fits(spec, u.task.id, u.core.actuation)
    return True


def run_misfit(spec: str, case_keys: list[tuple[str, str]]) -> str | None:
    """For a run spec that fits none of the (env id, actuation) pairs: the message naming why."""
    if kind(spec) != "run" or any(run_fits(spec, e, a) for e, a in case_keys):
        return None
    r = _run(spec)
    return (f"--policy {spec!r}: the model was trained on {r.env_id} with actuation="
            f"{r.env_kwargs.get('actuation', 'finite')!r}; the selected cases are {sorted(set(case_keys))}")


def build(spec: str, env):
    """The policy object for ``env`` (made with ``gym.make``), or None if the spec does not fit it.

    Raises:
        ValueError: the spec cannot be resolved (a name no controller is registered under, an
            unknown module, attribute, file), or a
            ``module:attr`` resolves to something without ``predict``.
    """
    k = kind(spec)
    if k == "registry":
        if spec not in baselines.available(env):
            names = sorted({c[-1] for c in baselines.combinations()})
            if spec not in names:
                raise ValueError(f"--policy {spec!r}: not a registered controller (registered: {', '.join(names)}), "
                                 "a module:attr or a model path")
            return None
        return baselines.make(spec, env)
    if k == "run":
        from agents.run_folder import RunPolicy, mismatches, space_mismatches

        run = _run(spec)
        u = env.unwrapped
        if not run_fits(spec, u.task.id, u.core.actuation):
            return None
        wrong = mismatches(run, u.task.id, u.core.actuation, u.core.observation) + space_mismatches(run, u)
        if wrong:
            raise ValueError(f"--policy {spec!r} does not fit this case: {'; '.join(wrong)}")
        return RunPolicy(run, u.observation_names)
    if k == "sb3":
        model = _sb3_model(spec)
        return model if spaces_match(model, env.unwrapped) else None
    obj = _object(spec)
    if hasattr(obj, "predict") and not isinstance(obj, type):
        return obj
    made = obj(env)
    if not hasattr(made, "predict"):
        raise ValueError(f"--policy {spec!r}: the factory returned {type(made).__name__}, "
                         "expected an object with predict(obs, deterministic=True)")
    return made


def reset(policy) -> None:
    """Call the policy's ``reset()`` if it has one (registered policies, stateful objects)."""
    fn = getattr(policy, "reset", None)
    if callable(fn):
        fn()


def decide(policy, obs: np.ndarray):
    """One decision, SB3-style: the action of ``predict(obs, deterministic=True)``."""
    action, _ = policy.predict(obs, deterministic=True)
    return action
