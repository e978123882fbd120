"""The environment registry: every environment is one :class:`EnvSpec`, looked up by name.

Specs arrive two ways, and the built-in ones use the first like any other package:

* the ``pamcts.envs`` entry-point group: an installed package declares
  ``[project.entry-points."pamcts.envs"] myenv = "mypkg.envs:SPEC"`` (an :class:`EnvSpec`, or a
  callable returning one or a list of them); the group is read on the first lookup;
* a Python call, :func:`register`. Processes this one spawns (evaluation workers, the daemon's α
  sweep) find such a spec too: the module that defines it is named in ``PAMCTS_ENV_MODULES``, which
  children inherit and import on their first lookup.
"""

from __future__ import annotations

import importlib
import logging
import os
import threading
from collections.abc import Iterable
from importlib.metadata import entry_points
from typing import Any

from agent.envs.spec import EnvSpec
from agent.models.base import ParamError

GROUP = "pamcts.envs"
MODULES_VAR = "PAMCTS_ENV_MODULES"
#: The built-in specs, used when the package's own entry points are not installed (a source checkout).
BUILTIN = ("agent.envs.builtin:SPECS",)

log = logging.getLogger("pamcts.envs")
_SPECS: dict[str, EnvSpec] = {}
_loaded = False
_loading = False  # the loading thread's own lookups (a plugin that registers) return at once
_lock = threading.RLock()  # a lookup from another thread waits until the specs are loaded
_broken: ParamError | None = None  # a module PAMCTS_ENV_MODULES names that cannot be imported


def register(spec: EnvSpec, *, replace: bool = False, module: str | None = None) -> EnvSpec:
    """Add ``spec`` under ``spec.name``; ``replace=True`` to overwrite one of that name.

    ``module``: the importable module that registers ``spec`` (default: the module of its ``model``
    factory), named in ``PAMCTS_ENV_MODULES`` so that spawned processes register it too.
    """
    if not isinstance(spec, EnvSpec):
        raise ParamError("spec", f"expected an EnvSpec, got {type(spec).__name__}")
    _load()
    if spec.name in _SPECS and _SPECS[spec.name] is not spec and not replace:
        raise ParamError("name", f"environment {spec.name!r} is already registered (pass replace=True)")
    _SPECS[spec.name] = spec
    _remember(module or getattr(spec.model, "__module__", None))
    return spec


def unregister(name: str) -> None:
    """Remove ``name`` (for tests and for replacing a spec by hand)."""
    _load()
    _SPECS.pop(name, None)


def get(name: str) -> EnvSpec:
    """The spec of ``name``; an unknown name raises :class:`ParamError` listing the known ones."""
    _load()
    try:
        return _SPECS[name]
    except (KeyError, TypeError):
        raise ParamError("env", f"unknown environment {name!r}; accepted: {', '.join(names())}") from None


def names() -> tuple[str, ...]:
    """The registered environment names, in registration order."""
    _load()
    return tuple(_SPECS)


def specs() -> tuple[EnvSpec, ...]:
    _load()
    return tuple(_SPECS.values())


def _remember(module: str | None) -> None:
    if not module or module in ("__main__", "__mp_main__") or module.startswith("agent.envs"):
        return  # __main__ is re-run by spawned children (as __mp_main__); the built-ins are found by name
    known = [m for m in os.environ.get(MODULES_VAR, "").split(",") if m]
    if module not in known:
        os.environ[MODULES_VAR] = ",".join([*known, module])


def _add(found: Any, origin: str) -> None:
    if callable(found) and not isinstance(found, EnvSpec):
        found = found()
    for spec in [found] if isinstance(found, EnvSpec) else list(found):
        if not isinstance(spec, EnvSpec):
            raise ParamError("env", f"{origin} gave a {type(spec).__name__}, not an EnvSpec")
        _SPECS.setdefault(spec.name, spec)


def _load_target(target: str) -> Any:
    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    return getattr(obj, attr) if attr else None


def _entry_points() -> Iterable[tuple[str, str, Any]]:
    for ep in entry_points(group=GROUP):
        yield ep.name, ep.value, ep.load


def _load() -> None:
    """Read the entry points, the built-ins and ``PAMCTS_ENV_MODULES`` once."""
    global _loaded, _loading
    if _loaded:
        if _broken is not None:
            raise _broken
        return
    with _lock:
        if _loaded or _loading:
            return
        _loading = True
        try:
            _load_all()
        finally:
            _loading = False
            _loaded = True
    if _broken is not None:
        raise _broken


def _load_all() -> None:
    """The entry points, then the built-ins, then the modules named in ``PAMCTS_ENV_MODULES``."""
    for name, value, load in _entry_points():
        try:
            _add(load(), f"entry point {name} = {value}")
        except Exception as e:  # noqa: BLE001 - a broken plugin must not take the others down
            log.warning("environment plugin %s = %s not loaded: %s: %s", name, value, type(e).__name__, e)
    for target in BUILTIN:
        _add(_load_target(target), target)
    global _broken
    for module in filter(None, os.environ.get(MODULES_VAR, "").split(",")):
        try:
            importlib.import_module(module)  # the module registers its specs when imported
        except ImportError as e:  # named by the user: an error, not a warning the next --env would hide
            _broken = ParamError(MODULES_VAR, f"module {module!r} cannot be imported ({e}); the variable names "
                                 "the importable modules that register environments, comma-separated")
            return




# -- shorthands: one lookup and one call ---------------------------------------------------------------


def make_params(env: str, sets: dict[str, str] | None = None) -> Any:
    """A validated params value of ``env`` from ``--set`` strings."""
    return get(env).make_params(sets)


def default_params(env: str) -> Any:
    """The stationary (training) parameters of ``env``."""
    return get(env).default_params()


def make_model(env: str, params: Any = None) -> Any:
    """The model of ``env`` bound to ``params`` (default: the stationary ones)."""
    return get(env).make_model(params)


def make_world(env: str, params: Any = None) -> Any:
    """The world of ``env`` with ``params`` (default: the stationary ones)."""
    return get(env).make_world(params)


def make_search(env: str, params: Any = None, config: Any = None) -> Any:
    """The fastest search of ``env`` on ``params`` with ``config`` (default: the spec's)."""
    return get(env).make_search(params, config)


def default_config(env: str) -> Any:
    """The search defaults of ``env``."""
    return get(env).search_config


def noisy_estimate(env: str, true: Any, sigma: dict[str, float], rng: Any) -> Any:
    """The paper's noise model on ``env``: ``true`` plus N(0, σ) on the keys of ``sigma``, kept valid."""
    from agent.estimation.noise import noisy_estimate as perturbed

    return perturbed(get(env), true, sigma, rng)


def _estimator(env: str, attr: str, what: str, field: str, params: Any, options: dict[str, Any]) -> Any:
    """Build the spec's estimator factory ``attr`` from ``params`` (default: stationary); a spec without one
    raises naming ``field`` and the envs that have one."""
    spec = get(env)
    factory = getattr(spec.estimation, attr)
    if factory is None:
        with_one = [s.name for s in specs() if getattr(s.estimation, attr) is not None]
        raise ParamError(field, f"{env} has no {what}; {what}s exist for {', '.join(with_one)}")
    return factory(params if params is not None else spec.default_params(), **options)


def make_estimator(env: str, current_params: Any = None, **options: Any) -> Any:
    """The transition estimator of ``env`` from the believed ``current_params`` (default: stationary)."""
    return _estimator(env, "estimator", "transition estimator", "mode", current_params, options)


def make_drift_estimator(env: str, params0: Any = None, **options: Any) -> Any:
    """The drift estimator of ``env`` (:mod:`agent.estimation.drift`) from ``params0`` (default: stationary)."""
    return _estimator(env, "drift_estimator", "drift estimator", "env", params0, options)


class RegistryValidator:
    """Checks wire params against the registered specs (what the nodes install into :mod:`schemas`)."""

    def check_env(self, env: str) -> None:
        get(env)

    def check_params(self, env: str, params: dict[str, Any]) -> None:
        get(env).params_from_dict(params)

    def check_sets(self, env: str, sets: dict[str, str]) -> None:
        get(env).check_change(sets)


__all__ = ["GROUP", "MODULES_VAR", "RegistryValidator", "default_config", "default_params", "get", "make_estimator",
           "make_model", "make_params", "make_search", "make_world", "names", "noisy_estimate", "register", "specs",
           "unregister", "make_drift_estimator"]
