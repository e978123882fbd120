"""``check_spec``: what gymnasium's env checker is for an env, for an :class:`~agent.envs.spec.EnvSpec`.

Everything the search, the α sweep and the daemon take for granted of a registered environment, checked
on a few sampled states: params that survive their ``to_dict()`` form (the wire and the result files
carry them so), a model whose ``initial`` and ``step`` are pure (the same state, action and seed give
the same outcome, and the state stepped from is left as it was: the search steps one state many times),
transition tables that are distributions, and a wire codec that decodes what it encodes to the same
planning state. Run it on a spec of your own before you use it (``pamcts envs --check NAME``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from agent.envs.spec import EnvSpec
from agent.errors import SpecCheckError

#: Tolerance of a table row's sum to 1.
SUM_TOLERANCE = 1e-9


def check_spec(spec: EnvSpec, params: Any = None, episodes: int = 3, steps: int = 20, seed: int = 0) -> None:
    """Check ``spec`` on ``params`` (default: its stationary params, and its example change's where it has
    one) over ``episodes`` random episodes of up to ``steps`` steps; raises :class:`SpecCheckError` listing
    every problem found."""
    problems = []
    for p in _params_to_check(spec, params, problems):
        model = spec.make_model(p)
        problems += _params_round_trip(spec, p)
        problems += _purity(model, episodes, steps, seed)
        problems += _tables(model)
        if spec.plannable_from_wire:
            problems += _codec(spec, model, p, episodes, steps, seed)
    if problems:
        raise SpecCheckError(spec.name, problems)


def _params_to_check(spec: EnvSpec, params: Any, problems: list[str]) -> list[Any]:
    """The params to check: ``params``, or the stationary ones and the example change's."""
    if params is not None:
        return [params]
    out = [spec.default_params()]
    if spec.example_change:
        try:
            out.append(spec.make_params(spec.merge_sets({}, spec.example_change)))
        except Exception as e:  # noqa: BLE001 - reported as a problem of the spec
            problems.append(f"example_change {dict(spec.example_change)} does not make params: {e}")
    return out


def _params_round_trip(spec: EnvSpec, params: Any) -> list[str]:
    """Params rebuilt from their ``to_dict()`` form equal them."""
    if not callable(getattr(params, "to_dict", None)):
        return [f"params: {type(params).__name__} has no to_dict()"]
    data = params.to_dict()
    try:
        back = spec.params_from_dict(data)
    except Exception as e:  # noqa: BLE001
        return [f"params: {data} do not rebuild from their to_dict() form: {e}"]
    return [] if back == params else [f"params: {data} rebuild as {back!r}, not {params!r}"]


def _same(a: Any, b: Any) -> bool:
    """Equal keys or outcomes (arrays compared element by element, NaN equal to NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, tuple | list) and isinstance(b, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b) or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def random_action(model: Any, rng: np.random.Generator) -> Any:
    """A uniform action of ``model``: an index, or for a box action (``act_dim``) a point of its box."""
    if getattr(model, "act_dim", None):
        return rng.uniform(model.low, model.high)
    return int(rng.integers(model.n_actions))


def _visited(model: Any, episodes: int, steps: int, seed: int) -> Iterator[tuple[Any, int, int]]:
    """(state, step, action) along ``episodes`` episodes of random actions on ``model``."""
    rng = np.random.default_rng(seed)
    for e in range(episodes):
        state = model.initial(np.random.default_rng([seed, e]))
        for t in range(min(steps, model.max_steps)):
            action = random_action(model, rng)
            yield state, t, action
            state, _, done = model.step(state, action, np.random.default_rng([seed, e, t]))
            if done:
                break


def _purity(model: Any, episodes: int, steps: int, seed: int) -> list[str]:
    """``initial`` and ``step`` give the same outcome for the same seed, and leave the state as it was."""
    problems = []
    a, b = model.initial(np.random.default_rng(seed)), model.initial(np.random.default_rng(seed))
    if not _same(model.key(a), model.key(b)):
        problems.append("initial: the same seed gave two start states")
    for state, t, action in _visited(model, episodes, steps, seed):
        before = model.key(state)
        first = model.step(state, action, np.random.default_rng([seed, t, 7]))
        if not _same(model.key(state), before):
            problems.append(f"step: stepping the state of step {t} changed it (the search steps a state many times)")
            break
        again = model.step(state, action, np.random.default_rng([seed, t, 7]))
        outcome = (model.key(first[0]), float(first[1]), bool(first[2]))
        if not _same(outcome, (model.key(again[0]), float(again[1]), bool(again[2]))):
            problems.append(f"step: the state of step {t}, action {action} and the same seed gave two outcomes")
            break
    return problems


def _tables(model: Any) -> list[str]:
    """A tabular model's tables: shapes that agree, probabilities that sum to 1, successors that are cells."""
    tb = getattr(model, "tables", None)
    if tb is None:
        return []
    problems = []
    shape = tb.probs.shape
    if len(shape) != 3 or any(x.shape != shape for x in (tb.nxt, tb.rbase, tb.rstep, tb.done)):
        return [f"tables: probs, nxt, rbase, rstep and done must share one (cells, actions, outcomes) shape, not "
                f"{[x.shape for x in (tb.probs, tb.nxt, tb.rbase, tb.rstep, tb.done)]}"]
    n_cells, n_actions, _ = shape
    if n_actions != model.n_actions:
        problems.append(f"tables: {n_actions} actions, the model says {model.n_actions}")
    if (tb.probs < 0).any() or not np.isfinite(tb.probs).all():
        problems.append("tables: probs must be finite and ≥ 0")
    sums = tb.probs.sum(axis=-1)
    bad = np.argwhere(np.abs(sums - 1.0) > SUM_TOLERANCE)
    if len(bad):
        c, a = bad[0]
        problems.append(f"tables: the outcomes of cell {c}, action {a} sum to {float(sums[c, a])!r}, not 1 "
                        f"({len(bad)} (cell, action) pair{'s' if len(bad) > 1 else ''} in all)")
    if (tb.nxt < 0).any() or (tb.nxt >= n_cells).any():
        problems.append(f"tables: nxt must name cells in [0, {n_cells})")
    if not (np.isfinite(tb.rbase).all() and np.isfinite(tb.rstep).all()):
        problems.append("tables: rbase and rstep must be finite")
    if not 0 <= int(tb.start) < n_cells:
        problems.append(f"tables: start {tb.start} is not a cell in [0, {n_cells})")
    return problems


def _codec(spec: EnvSpec, model: Any, params: Any, episodes: int, steps: int, seed: int) -> list[str]:
    """The wire's observation (and snapshot) decode to the planning state of the world they came from."""
    world = spec.make_world(params)
    rng = np.random.default_rng(seed)
    for e in range(episodes):
        world.reset(seed + e)
        for _ in range(steps):
            obs = spec.wire.encode_observation(model, world)
            snap = spec.snapshot(model, world)
            numbers = list(obs) + list(snap or [])
            if not all(isinstance(x, int | float) and math.isfinite(x) for x in numbers):
                return [f"codec: the observation at step {world.t} is not a list of finite numbers: {numbers[:8]}"]
            try:
                state = spec.decode(model, obs, world.t, snap)
            except Exception as e:  # noqa: BLE001
                return [f"codec: the observation at step {world.t} does not decode: {e}"]
            if not _same(model.key(state), model.key(world.model_state())):
                return [f"codec: the observation at step {world.t} decodes to another state than the world's"]
            _, _, terminated, truncated = world.step(random_action(model, rng))
            if terminated or truncated:
                break
    return []


__all__ = ["SUM_TOLERANCE", "SpecCheckError", "check_spec"]
