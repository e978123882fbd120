"""One online agent: the params in force → a planner on their model → the stale Q of their problem → the α
chosen for them → a sweep request when α must be chosen again → seeded decisions.

:class:`OnlineAgent` is the core that both online front ends share: the agent daemon
(:mod:`agent.nodes.daemon`: mailbox, transport and a sweep worker process) and the NS-Gym agent
(:mod:`agent.nsgym`: reading the planning env, anticipation, unrolling). It builds every search through
:func:`agent.planner.build_search`, so any registered spec works in both, and it keeps

* the searches by problem (the stationary params: a map) and shape, re-bound to each new params value of
  the same problem (:meth:`OnlineAgent.search_for`) — re-binding costs ~1 ms where a new Bellman search on
  the gymnasium cliff costs 17–38 ms;
* the stale Q of each problem (:class:`StaleQCache`);
* the α chosen for each params value (``chosen``), so params seen before need no sweep;
* the sweep in flight (:class:`SweepRequest`), which a newer change supersedes, and the re-sweep rule
  (:class:`ResweepRule`) that decides when drifting params are swept again.

A request is run by :func:`run_sweep` (in this process, or in the daemon's worker) and its result handed
back with :meth:`OnlineAgent.alpha_selected`. Seeds come from :mod:`agent.seeding`: the decision seed
from the run seed, the episode and the step; the sweep seed from the run seed and the params values.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from agent.alpha import SweepConfig, SweepResult, select_alpha
from agent.envs.spec import EnvSpec
from agent.errors import ParamError
from agent.pamcts import Decision, Planner, planner_for, takes_value
from agent.planner import SearchChoice, build_search
from agent.search.types import Budget, SearchConfig
from agent.seeding import decision_seed, params_key, sweep_seed

#: Searches an online agent keeps (by problem and shape), least recently used dropped first.
SEARCHES_KEPT = 16
#: Stale Qs kept (one per problem: a map), least recently used dropped first.
QS_KEPT = 16


# -- when α is swept again ------------------------------------------------------------------------


def _numbers(value: Any, path: str = "") -> dict[str, float]:
    """The numeric leaves of a ``to_dict()`` value by path (lists by index; strings and flags skipped)."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _numbers(item, f"{path}.{key}").items()}
    if isinstance(value, list | tuple):
        return {k: v for i, item in enumerate(value) for k, v in _numbers(item, f"{path}[{i}]").items()}
    if isinstance(value, int | float) and not isinstance(value, bool):
        return {path: float(value)}
    return {}


def _strings(value: Any) -> Any:
    if isinstance(value, dict):
        return [(k, _strings(v)) for k, v in sorted(value.items())]
    if isinstance(value, list | tuple):
        return [_strings(v) for v in value]
    return value if isinstance(value, str) else None


def distance(a: Any, b: Any) -> float:
    """How far params ``a`` lie from ``b`` (params values or their ``to_dict()`` forms): the largest change of
    a number, relative to its size where that is above 1 (a probability moves in absolute terms, a gravity
    of 9.8 relatively). Params of another shape (another map) are infinitely far."""
    a = a.to_dict() if hasattr(a, "to_dict") else a
    b = b.to_dict() if hasattr(b, "to_dict") else b
    na, nb = _numbers(a), _numbers(b)
    if set(na) != set(nb) or _strings(a) != _strings(b):
        return math.inf
    return max((abs(na[k] - nb[k]) / max(1.0, abs(nb[k])) for k in na), default=0.0)


@dataclass(frozen=True)
class ResweepRule:
    """When drifting params are swept again: only once they moved at least ``move`` (:func:`distance`) from
    those of the last sweep, *and* at least ``seconds`` after it started *and* ``steps`` decisions after it.
    All 0 (the default) sweeps on every new params value, which is right for a few discrete changes; an
    estimate every step needs a rule, or every sweep is cancelled by the next one before it ends."""

    move: float = 0.0
    seconds: float = 0.0
    steps: int = 0

    def __post_init__(self) -> None:
        for name, value in (("resweep_move", self.move), ("resweep_s", self.seconds), ("resweep_steps", self.steps)):
            if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ParamError(name, f"{value!r}: expected a number >= 0")

    def due(self, params: Any, swept: Any, elapsed_s: float, elapsed_steps: int = 0) -> tuple[bool, bool]:
        """``(due, waiting)``: whether to sweep for ``params`` now, given the last sweep's params ``swept`` (None:
        none yet), started ``elapsed_s`` seconds and ``elapsed_steps`` decisions ago; ``waiting``: moved far
        enough, held back by the interval alone (worth asking again soon)."""
        if swept is None:
            return True, False
        if distance(params, swept) < self.move:
            return False, False
        if elapsed_s < self.seconds or elapsed_steps < self.steps:
            return False, True
        return True, False


#: The default rule: sweep on every new params value.
EVERY_CHANGE = ResweepRule()


# -- what the agent asks for, and how it is run ----------------------------------------------------------


@dataclass(frozen=True)
class SweepRequest:
    """One α sweep the online agent asks for: the params value (its ``to_dict()`` form) and its version, the
    episodes' step limit, the seed, and how to search and sweep. Self-contained and picklable, so it runs
    anywhere :func:`run_sweep` can (the daemon's worker process, or in line)."""

    version: int
    params: dict
    seed: int
    max_steps: int | None
    choice: SearchChoice
    config: SweepConfig
    start: tuple[Any, int] | None = None  # (state, step) every episode starts from (None: the model's start)

    def warm_up(self) -> SweepRequest:
        """A tiny sweep of the same kind (two α, two iterations, five steps): it compiles what the real sweeps
        will run."""
        tiny = self.config.replace(grid=(0.0, 1.0), iterations=2, horizon=5, time_budget_s=5.0,
                                   searches=None if self.config.searches is None else 2)
        return replace(self, config=tiny, seed=0)


class StaleQCache:
    """The stale Q of each problem (keyed by its stationary params), loaded once; ``None`` source: no Q."""

    def __init__(self, spec: EnvSpec, source: str | None = "dqn", checkpoint: str | None = None) -> None:
        self.spec, self.source, self.checkpoint = spec, source, checkpoint
        self._qs: OrderedDict[str, Any] = OrderedDict()

    def __call__(self, params: Any) -> Any:
        """The stale Q of ``params``' problem (CheckpointError: a file that does not fit it)."""
        if self.source is None:
            return None
        key = params_key(self.spec.stationary_params(params))
        q = self._qs.get(key)
        if q is None:
            from agent.policies.stale import stale_q

            q = stale_q(self.spec.name, self.source, self.checkpoint, params)
            self._qs[key] = q
            if len(self._qs) > QS_KEPT:
                self._qs.popitem(last=False)
        else:
            self._qs.move_to_end(key)
        return q


class SearchCache:
    """Searches by problem, shape and search choice; each re-bound to the next model of its problem where it
    can be (``exact``: re-bound to decide as a fresh search would, else the cheaper, looser leaf bound)."""

    def __init__(self, spec: EnvSpec, config: SearchConfig | None = None, c: float | None = None,
                 exact: bool = True) -> None:
        self.spec, self.config, self.c, self.exact = spec, config, c, exact
        self._searches: OrderedDict[tuple, Any] = OrderedDict()

    def _key(self, model: Any, choice: SearchChoice) -> tuple:
        tables = getattr(model, "tables", None)
        shape = tables.probs.shape if tables is not None else type(model).__name__
        return params_key(self.spec.stationary_params(model.params)), shape, int(model.max_steps), choice

    def __call__(self, model: Any, choice: SearchChoice) -> Any:
        """A warmed-up search of ``choice`` on ``model``."""
        key = self._key(model, choice)
        search = self._searches.get(key)
        if search is not None:
            self._searches.move_to_end(key)
            if search.model is model or self._rebound(search, model):
                return search
        search = build_search(self.spec, model.params, choice, self.config, c=self.c, model=model)
        search.warm_up()
        self._searches[key] = search
        if len(self._searches) > SEARCHES_KEPT:
            self._searches.popitem(last=False)
        return search

    def _rebound(self, search: Any, model: Any) -> bool:
        if not hasattr(search, "rebind"):
            return False
        try:
            search.rebind(model, exact=self.exact)
        except (TypeError, ValueError):
            return False
        return True


def run_sweep(spec: EnvSpec, request: SweepRequest, q: Any, searches: SearchCache | None = None,
              cancelled: Any = None) -> SweepResult:
    """Run ``request`` on the model of its params, mixing the stale Q ``q`` (its searches from ``searches``, or
    a new one); ``cancelled()`` is polled between episodes."""
    params = spec.params_from_dict(request.params)
    model = spec.make_model(params, request.max_steps)
    search = (searches or SearchCache(spec))(model, request.choice)
    return select_alpha(search, q, request.config, seed=request.seed, start=request.start, cancelled=cancelled)


# -- the agent --------------------------------------------------------------------------------------


class OnlineAgent:
    """The params in force, the planner on them, the stale Q of their problem and the α chosen for them.

    ``choice``: the decisions' search (:func:`agent.planner.choose_search`); ``sweep``: how α is swept on a
    change (None: never: α stays as it is); ``fixed_alpha``: the α kept on every change without a sweep
    (None: swept); ``alpha``: the α to start with (None: 1, the stale policy alone, on the params its Q was
    learned on, stored as their choice, and 1 until the first sweep ends on others); ``resweep``: when
    drifting params are swept again; ``seed``: the run seed; ``q_source`` / ``checkpoint``: the stale Q
    (:func:`agent.policies.stale.stale_q`; None: no Q); ``max_steps``: the episodes' step limit (None: the
    model's); ``search_config`` / ``c``: search settings over the spec's; ``exact_rebind``: see
    :class:`SearchCache`. ``remember``: α chosen for a params value is kept for it (the daemon: the same
    change again needs no sweep; off where a sweep depends on more than the params, e.g. on its start
    state); ``q_at_alpha_zero``: the planner gets the stale Q even at α = 0 (its values are published, and a
    search with nothing at the deadline falls back to it; off: Q is not evaluated where it is not mixed).
    """

    def __init__(self, spec: EnvSpec, choice: SearchChoice, *, params: Any = None, alpha: float | None = None,
                 fixed_alpha: float | None = None, sweep: SweepConfig | None = None,
                 resweep: ResweepRule = EVERY_CHANGE, seed: int = 0, q_source: str | None = "dqn",
                 checkpoint: str | None = None, max_steps: int | None = None,
                 search_config: SearchConfig | None = None, c: float | None = None, exact_rebind: bool = True,
                 remember: bool = True, q_at_alpha_zero: bool = True, model: Any = None) -> None:
        self.spec, self.choice, self.seed = spec, choice, seed
        self.sweep, self.resweep, self.fixed_alpha = (None if fixed_alpha is not None else sweep), resweep, fixed_alpha
        self.max_steps, self.remember, self.q_at_alpha_zero = max_steps, remember, q_at_alpha_zero
        self.qs = StaleQCache(spec, q_source, checkpoint)
        self.searches = SearchCache(spec, search_config, c, exact_rebind)
        self.params = spec.default_params() if params is None else params
        self.version = 0
        self.q = self.qs(self.params)  # CheckpointError for a file that does not fit the problem
        self.chosen: dict[str, float] = {}  # params_key -> the α chosen for them
        self.alpha = self._start_alpha(fixed_alpha if fixed_alpha is not None else alpha)
        self.planner: Planner | None = None
        self.plan_on(model or spec.make_model(self.params, max_steps))
        self.pending: SweepRequest | None = None  # the sweep in flight
        self._swept: dict | None = None  # the params of the last sweep started (the re-sweep rule's reference)
        self.sweep_started = 0.0  # perf_counter() when the last sweep was asked for
        self._swept_step, self.steps = 0, 0  # decisions made when it was, and so far
        self.waiting = False  # moved far enough to sweep, held back by the re-sweep rule's interval

    def _start_alpha(self, alpha: float | None) -> float:
        if alpha is not None:
            return float(alpha)
        if self.remember and self.params == self.spec.stationary_params(self.params):
            self.chosen[params_key(self.params)] = 1.0
        return 1.0

    @property
    def sweep_choice(self) -> SearchChoice:
        """The search a sweep runs: the decisions' own, searched afresh at every decision (no graph reuse)."""
        return replace(self.choice, reuse=False, iteration_cap=None)

    @property
    def model(self) -> Any:
        """The model the decisions plan on."""
        return self.planner.search.model

    # -- what the decisions plan on ---------------------------------------------------------------------

    def plan_on(self, model: Any, q: Any = None, choice: SearchChoice | None = None) -> None:
        """Decide on ``model`` from the next decision on: the search of ``choice`` (default: the decisions')
        for its problem, re-bound to it, mixing ``q`` (default: the stale Q of the params in force; another
        for a model of other states, e.g. tables unrolled over the steps)."""
        self._plan(self.searches(model, choice or self.choice), self.q if q is None else q)

    def _plan(self, search: Any, q: Any) -> None:
        """The planner of ``search``, ``q`` and α (a new one only when one of them changed)."""
        self._planned_q = q  # what the planner mixes once α is above 0
        q = q if self.alpha > 0 or self.q_at_alpha_zero or takes_value(search) else None
        p = self.planner
        if p is None or p.search is not search or p.q_fn is not q:
            self.planner = planner_for(search, q, self.alpha, self.choice.iteration_cap)
        else:
            p.alpha = self.alpha

    def set_params(self, params: Any, version: int | None = None, model: Any = None,
                   start: tuple[Any, int] | None = None) -> SweepRequest | None:
        """Plan on ``params`` (their ``model``, default: built with the step limit in force) from the next
        decision on, with their problem's stale Q and α where it is known, and return the sweep they need
        now, if any (its episodes from ``start``; a sweep in flight is superseded either way). A Q that cannot
        be loaded for a new problem raises before anything changes."""
        q = self.qs(params)
        self.params, self.q = params, q
        self.version = self.version + 1 if version is None else version
        self.plan_on(model or self.spec.make_model(params, self.max_steps))
        known = self.known_alpha()
        if known is not None:  # these exact params have an α already: no sweep
            if self.sweep is not None:
                self.pending, self._swept, self.waiting = None, params.to_dict(), False
            self._put_alpha(known)
            return None
        return self.due_sweep(start)

    def set_limit(self, max_steps: int | None) -> SweepRequest | None:
        """Plan for episodes of ``max_steps`` (None or the limit in force: nothing changes); α chosen for
        another limit is swept again (the request returned)."""
        if max_steps is None or max_steps == self.model.max_steps:
            return None
        self.max_steps = max_steps
        self.plan_on(self.spec.make_model(self.params, max_steps))
        if self.sweep is None:
            return None
        self.chosen.clear()
        return self._request()

    def new_episode(self, alpha: float | None = None) -> None:
        """An episode starts that owes nothing to the sweeps before (the NS-Gym agent's episodes restart the
        drift): the re-sweep rule starts afresh, a sweep in flight is dropped, and ``alpha`` (where given) is
        in force."""
        self._swept, self.pending, self.waiting = None, None, False
        if alpha is not None:
            self._put_alpha(alpha)

    # -- α ------------------------------------------------------------------------------------------------

    def known_alpha(self, params: Any = None) -> float | None:
        """The α these params (default: those in force) have without a sweep: the fixed one, or the one
        chosen for them before; None: they need a sweep."""
        if self.fixed_alpha is not None:
            return self.fixed_alpha
        if not self.chosen:
            return None
        return self.chosen.get(params_key(self.params if params is None else params))

    def due_sweep(self, start: tuple[Any, int] | None = None) -> SweepRequest | None:
        """The sweep of the params in force (its episodes from ``start``, default the model's start) if the
        re-sweep rule allows it now (else None; ``waiting`` says whether it held it back by its interval
        only, to be asked again)."""
        if self.sweep is None:
            return None
        due, self.waiting = self.resweep.due(self.params, self._swept, time.perf_counter() - self.sweep_started,
                                             self.steps - self._swept_step)
        return self._request(start) if due else None

    def _request(self, start: tuple[Any, int] | None = None) -> SweepRequest:
        params = self.params.to_dict()
        self.pending = SweepRequest(self.version, params, sweep_seed(self.seed, params), self.max_steps,
                                    self.sweep_choice, self.sweep, start)
        self._swept, self.sweep_started, self._swept_step = params, time.perf_counter(), self.steps
        return self.pending

    def alpha_selected(self, request: SweepRequest, result: SweepResult | dict | None) -> float | None:
        """Put the α of ``request``'s sweep in force and store it for its params; None where the request is
        not the one in flight (superseded) or the sweep failed (``result`` None: α stays)."""
        if request is not self.pending:
            return None
        self.pending = None
        if result is None:
            return None
        alpha = float(result["alpha"] if isinstance(result, dict) else result.alpha)
        if self.remember:
            self.chosen[params_key(request.params)] = alpha
        self._put_alpha(alpha)
        return alpha

    def take_up(self, chosen: Mapping[str, float], max_steps: int | None = None) -> float | None:
        """Take up α chosen before (``params_key`` -> α, for episodes of ``max_steps``; a restarted agent's): the
        params in force take theirs at once where it is there; returns it (None: they still need a sweep, or this agent
        does not remember α per params)."""
        if not self.remember:
            return None
        if max_steps is not None and max_steps != self.model.max_steps:
            self.max_steps = max_steps
            self.plan_on(self.spec.make_model(self.params, max_steps))
        self.chosen.update({str(k): float(v) for k, v in chosen.items()})
        known = self.known_alpha()
        if known is not None:
            self._put_alpha(known)
        return known

    def _put_alpha(self, alpha: float) -> None:
        self.alpha = alpha
        self._plan(self.planner.search, self._planned_q)

    # -- decisions ----------------------------------------------------------------------------------------

    def decide(self, state: Any, episode: int, step: int, budget: Budget) -> Decision:
        """PA-MCTS's decision at ``state`` (step ``step`` of ``episode``) within ``budget``, seeded by the run
        seed, the episode and the step."""
        self.steps += 1
        return self.planner.decide(state, step, budget, seed=decision_seed(self.seed, episode, step))


__all__ = ["EVERY_CHANGE", "OnlineAgent", "ResweepRule", "SearchCache", "StaleQCache", "SweepRequest", "distance",
           "run_sweep"]
