"""Re-decide a recording: the agent's planner run again on every recorded state, to the same decisions.

For each recorded :class:`~schemas.messages.Decision` the state it answered is searched again with the
model of the params version it names (the recorded estimate of that sequence number; version 0: the
simulator's recorded start params), its α, the stale Q of that problem, an iteration budget equal to
the recorded iteration count and the run's decision seed (:func:`agent.seeding.decision_seed`).
A time-budgeted search that stopped after k iterations is the same search as one budgeted k
iterations, so the actions and the Ḡ per action come out the same when the code, the seed and the
checkpoint are.
"""

from __future__ import annotations

import math
from typing import Any

from agent.nodes.recording import Recording


def _params_by_estimate(rec: Recording, spec: Any) -> dict[int | None, Any]:
    """estimate seq -> the params the agent planned with (None: the start params, before any estimate)."""
    start = next((m.params for _, m in rec.decoded("true_params") if m.version == 0), None)
    out: dict[int | None, Any] = {None: spec.make_params({}) if start is None else spec.params_from_dict(start)}
    for _, e in rec.decoded("param_estimate"):
        out[e.seq] = spec.params_from_dict(e.params)
    return out


def _estimate_of(m: Any) -> int | None:
    """The estimate a recorded decision planned with: its ``estimate_seq`` (a recording made before decisions
    carried it: its params version, which was the estimate's seq then, 0 for the start params)."""
    if m.estimate_seq is not None:
        return m.estimate_seq
    return None if m.params_version == 0 else m.params_version


def _same_g(recorded: list[float | None], g: Any) -> bool:
    again = [None if x != x else float(x) for x in g]
    return len(recorded) == len(again) and all(
        (a is None and b is None) or (a is not None and b is not None and math.isclose(a, b, rel_tol=1e-12))
        for a, b in zip(recorded, again, strict=True))


def redecide(rec: Recording, seed: int = 0, checkpoint: str | None = None, limit: int | None = None,
             preset: str = "best") -> dict[str, Any]:
    """Search every recorded decision's state again (at most ``limit`` of them), in the recorded order, with
    the search the agent's ``preset`` names: one search per params version, as the agent keeps it (a search
    that reuses its graph continues it through an episode's decisions) and the recorded α of each
    decision. Returns the counts and the first mismatches ``(episode, step, recorded action, action again)``."""
    from agent.envs import get as get_env
    from agent.models import ParamError
    from agent.nodes.daemon import model_state
    from agent.pamcts import Planner
    from agent.planner import build_search, choose_search
    from agent.policies.stale import stale_q
    from agent.search.types import Budget
    from agent.seeding import decision_seed

    env = rec.env
    if env is None:
        raise ParamError("recording", f"{rec.path} holds no state: nothing to re-decide")
    spec = get_env(env)
    params = _params_by_estimate(rec, spec)
    planners: dict[int | None, Any] = {}
    choice = choose_search(spec, preset)
    out = {"env": env, "seed": seed, "decisions": 0, "same_action": 0, "same_g": 0, "no_state": 0,
           "unknown_version": 0, "mismatches": []}
    for _, m, _, s in rec.answered():
        if limit is not None and out["decisions"] >= limit:
            break
        if s is None:
            out["no_state"] += 1
            continue
        key = _estimate_of(m)
        if key not in params:
            out["unknown_version"] += 1
            continue
        if key not in planners:
            p = params[key]
            search = build_search(spec, p, choice)
            search.warm_up()
            planners[key] = Planner(search, stale_q(env, checkpoint=checkpoint, params=p), m.alpha)
        planner = planners[key]
        planner.alpha = m.alpha
        d = planner.decide(model_state(spec, planner.search.model, s), s.step, Budget(iterations=m.iterations),
                           seed=decision_seed(seed, m.episode, m.step))
        out["decisions"] += 1
        out["same_action"] += d.action == m.action
        out["same_g"] += _same_g(m.g_values, d.g)
        if d.action != m.action and len(out["mismatches"]) < 10:
            out["mismatches"].append((m.episode, m.step, m.action, d.action))
    return out
