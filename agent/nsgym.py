"""PA-MCTS as an NS-Gym agent: ``get_agent(env_id, **options)``, shaped as the competition's ``submission.get_agent``.

The agent's ``get_action(obs, planning_env) -> int`` (and ns_gym's ``act``) reads the planning env
into a registered spec's params (:class:`~agent.envs.nsgym.NSGymSpec`), re-binds our compiled search
to them — the Bellman search on tabular models, the compiled UCT on CartPole — and decides with
PA-MCTS under an iteration or millisecond budget, mixing the stale Q of the spec.

Where the planning env does not carry the current parameters (NS-Gym's change-flag-only and
no-notification levels give the initial ones) the agent plans on a drift estimate fitted to its own
transitions (``agent.estimation.drift``). NS-Gym applies an update at the start of ``step``, before the
move, so even a fully notified planning env holds the parameters of the *previous* move: the agent
plans ``anticipate`` steps ahead along the trend (the parameters' change per step). α follows the drift
by :class:`AlphaRule`. Nothing here imports ``ns_gym`` except to register the agent as a ``base.Agent``, nor the
competition template's ``AAMAS_Comp`` except to make the agent its ``ModelBasedAgent`` (:func:`agent_class`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections import OrderedDict, deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.alpha import SweepConfig
from agent.envs import get as get_env
from agent.envs import names as env_names
from agent.models.base import ParamError, check_max_steps, with_limit
from agent.online import OnlineAgent, ResweepRule, SweepRequest, run_sweep
from agent.pamcts import Decision
from agent.planner import check_iteration_cap, choose_search
from agent.search.types import Budget
from agent.seeding import decision_seed

ESTIMATE = ("auto", "always", "never")
Q_SOURCES = ("auto", "dqn", "stale-vi", None)
#: Models kept per agent, keyed by their params (NS-Gym's schedules revisit the same values every episode).
MODEL_CACHE = 512
#: Node slots (cells x steps x steps) above which the unrolled model is not built (``unroll`` falls back to
#: ``anticipate``): FrozenLake's 16 cells over 100 steps take 163k, the cliff's 48 over 1000 would take 48M.
UNROLL_MAX_KEYS = 2_000_000
#: The last decisions an agent keeps (``agent.decisions``: action, Ḡ, iterations, ms of each).
DECISIONS_KEPT = 1000


@dataclass(frozen=True)
class AlphaRule:
    """When α is re-selected as the parameters drift.

    A sweep runs at the first decision, and later only when the planned-on params have moved at least
    ``distance`` (:func:`agent.online.distance`, the daemon's rule too) from those of the last sweep *and*
    ``every`` decisions have passed since it (:meth:`resweep`). The sweep (:meth:`sweep_config`) scores every
    α on the model's tables (tabular models with a stale Q; other models keep ``fixed``); ``iterations``: per
    search of the sweep; ``searches``: searches per reachable cell (None: the sweep's adaptive rounds, slower).
    """

    distance: float = 0.1
    every: int = 10
    grid: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    iterations: int = 100
    searches: int | None = 16
    fixed: float = 0.0

    def __post_init__(self) -> None:
        if not self.distance >= 0.0:
            raise ParamError("alpha_rule.distance", f"{self.distance!r} is outside the accepted range [0, inf)")
        if not 1 <= self.every <= 1_000_000:
            raise ParamError("alpha_rule.every", f"{self.every!r} is outside the accepted range [1, 1e6]")
        if not self.grid or any(not 0.0 <= a <= 1.0 for a in self.grid):
            raise ParamError("alpha_rule.grid", "α values must lie in [0, 1]")
        if not 1 <= self.iterations <= 100_000:
            raise ParamError("alpha_rule.iterations", f"{self.iterations!r} is outside the accepted range [1, 1e5]")
        if not 0.0 <= self.fixed <= 1.0:
            raise ParamError("alpha_rule.fixed", f"{self.fixed!r} is outside the accepted range [0, 1]")
        if self.searches is not None and self.searches < 2:
            raise ParamError("alpha_rule.searches", f"{self.searches!r} is outside the accepted range [2, inf)")

    def sweep_config(self, spec: Any, max_steps: int) -> SweepConfig:
        """The sweep this rule runs on ``spec``'s model: its grid, iterations and searches, scored on the tables
        over the episode's ``max_steps`` (the rest the spec's preset fills in)."""
        return SweepConfig.for_preset(spec.preset(), grid=self.grid, iterations=self.iterations, score="tables",
                                      searches=self.searches, horizon=max_steps)

    def resweep(self) -> ResweepRule:
        """When the rule sweeps again: a move of ``distance`` and ``every`` decisions since the last sweep."""
        return ResweepRule(move=self.distance, steps=self.every)


@dataclass(frozen=True)
class AgentOptions:
    """Everything ``get_agent`` accepts (as keyword arguments).

    * ``iterations`` / ``budget_ms``: the budget of one decision (either or both; default 20 ms).
    * ``iteration_cap``: under ``budget_ms`` alone a decision also stops after this many iterations (None:
      the spec's best preset's, :attr:`agent.envs.Preset.iteration_cap`, 300 on CartPole; 0: none).
    * ``alpha``: a fixed α ("preset", the default: the spec's best preset's ``drift.alpha``, 0: the stale Q
      measured no better than none on NS-Gym's drifts, see docs/nsgym.md), or None: :class:`AlphaRule`
      ``alpha_rule`` re-selects it as the params drift.
    * ``q``: the stale Q's source (:func:`agent.policies.stale.stale_q`: ``"dqn"``, ``"stale-vi"``; ``"auto"``:
      value iteration on the stationary model where the env is tabular — it fits any map — else the DQN).
    * ``gamma``, ``c``, ``max_depth``, ``leaf``: search settings (None: the best preset's
      (:class:`agent.envs.spec.DriftPreset`): γ 0.99, or 0.995 on the unrolled model, the ``"bound"`` leaf, or
      the exact ``"discounted"`` one on the unrolled model; the spec's depth; the Bellman search's own c on
      tabular models). A ``leaf`` given applies to both.
    * ``reuse``: tabular models keep the search graph between the decisions of an episode while the model
      stays the same (a drifted model starts a fresh graph: the old values measured worse as a warm start);
      None: the preset's (on for tabular models).
    * ``anticipate``: steps of lookahead along the trend the search plans at (1: the params of the
      coming move, which NS-Gym applies before it; 0: the planning env's as they are).
    * ``unroll``: tabular models plan on tables that follow the trend at every future step (the steps
      unrolled into one model, :mod:`agent.models.unrolled`) instead of the params ``anticipate`` steps on;
      None: where the planning env carries the current params (a measured trend; an estimated one
      extrapolated over the whole episode measured no better, see docs/nsgym.md). Only where the unrolled
      model stays small (:data:`UNROLL_MAX_KEYS`); elsewhere ``anticipate`` applies.
    * ``estimate``: ``"auto"`` fits the drift to the agent's own transitions when the planning env does
      not carry the current params (no ``delta_change_notification``); ``"always"``; ``"never"``. A spec without
      a drift estimator (the box actions' so far) plans on the params the planning env shows.
    * ``estimator``: keyword options of the spec's drift estimator (:mod:`agent.estimation.drift`).
    * ``fixed``: params (the spec's ``params_from_dict`` form) that override what the planning env reads:
      NS-Gym's FrozenLake planning env always carries FrozenLake-v1's default 4x4 map, so another map is
      given here (``fixed={"map": ["SFFH", "FFFF", "HFFG"]}``).
    * ``trend_window``: decisions over which the trend of notified params is measured.
    * ``max_steps``: the episode's step limit (None: the planning env's time limit, else the spec's).
    * ``seed``: decision seeds derive from it, the episode and the step.
    * ``freeze_after``: from this step of an episode on, the params the agent plans on stay those it believed
      then, with no trend (the competition's resilience criterion: a frozen estimate); None: never.
    """

    iterations: int | None = None
    budget_ms: float | None = 20.0
    iteration_cap: int | None = None
    alpha: float | str | None = "preset"
    alpha_rule: AlphaRule = AlphaRule()
    q: str | None = "auto"
    gamma: float | None = None
    c: float | None = None
    max_depth: int | None = None
    reuse: bool | None = None
    anticipate: float = 1.0
    estimate: str = "auto"
    estimator: Mapping[str, Any] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    trend_window: int = 10
    max_steps: int | None = None
    unroll: bool | None = None
    leaf: str | None = None
    seed: int = 0
    freeze_after: int | None = None

    def __post_init__(self) -> None:
        if self.iterations is None and self.budget_ms is None:
            raise ParamError("budget", "give iterations or budget_ms")
        Budget(iterations=self.iterations, ms=self.budget_ms)  # validates both
        check_iteration_cap(self.iteration_cap)
        if isinstance(self.alpha, str) and self.alpha != "preset":
            raise ParamError("alpha", f"{self.alpha!r}; accepted: a number in [0, 1], 'preset' or None")
        if isinstance(self.alpha, float | int) and not 0.0 <= self.alpha <= 1.0:
            raise ParamError("alpha", f"{self.alpha!r} is outside the accepted range [0, 1]")
        from agent.search.dp import LEAVES

        if self.leaf is not None and self.leaf not in LEAVES:
            raise ParamError("leaf", f"{self.leaf!r}; accepted: {', '.join(LEAVES)}")
        if not isinstance(self.alpha_rule, AlphaRule):
            object.__setattr__(self, "alpha_rule", AlphaRule(**dict(self.alpha_rule)))
        if self.q not in Q_SOURCES:
            raise ParamError("q", f"{self.q!r}; accepted: {', '.join(str(q) for q in Q_SOURCES)}")
        if self.estimate not in ESTIMATE:
            raise ParamError("estimate", f"{self.estimate!r}; accepted: {', '.join(ESTIMATE)}")
        if not 0.0 <= self.anticipate <= 1000.0:
            raise ParamError("anticipate", f"{self.anticipate!r} is outside the accepted range [0, 1000]")
        if not 1 <= self.trend_window <= 10_000:
            raise ParamError("trend_window", f"{self.trend_window!r} is outside the accepted range [1, 10000]")
        if self.max_steps is not None:
            check_max_steps(self.max_steps)
        if self.freeze_after is not None and not (isinstance(self.freeze_after, int) and self.freeze_after >= 0):
            raise ParamError("freeze_after", f"{self.freeze_after!r} is outside the accepted range [0, inf), or None")


def spec_for(env_id: str) -> Any:
    """The registered spec whose NS-Gym ids include ``env_id`` (``"FrozenLake-v1"``, ``"CartPole-v1"``)."""
    for name in env_names():
        spec = get_env(name)
        if spec.nsgym is not None and (env_id in spec.nsgym.ids or env_id == name):
            return spec
    raise ParamError("env_id", f"{env_id!r} is not an NS-Gym env we plan on; accepted: {', '.join(env_ids())}")


def env_ids() -> tuple[str, ...]:
    """The NS-Gym env ids :func:`get_agent` plans on: those of every registered spec with an NS-Gym adapter."""
    return tuple(i for name in env_names() if (spec := get_env(name)).nsgym is not None for i in spec.nsgym.ids)


class TrendTracker:
    """The change per step of each drifting scalar, from the params seen over the last ``window`` steps."""

    def __init__(self, window: int) -> None:
        self.seen: deque[tuple[int, dict[str, float]]] = deque(maxlen=window + 1)

    def add(self, t: int, scalars: Mapping[str, float]) -> None:
        if self.seen and self.seen[-1][0] >= t:
            self.seen.clear()
        self.seen.append((t, dict(scalars)))

    def trend(self) -> dict[str, float]:
        if len(self.seen) < 2:
            return {}
        (t0, a), (t1, b) = self.seen[0], self.seen[-1]
        return {k: (b[k] - a[k]) / (t1 - t0) for k in b if k in a and b[k] != a[k]}


class NSGymAgent:
    """PA-MCTS on an NS-Gym env: ``get_action(obs, planning_env) -> int``; ``act`` is the same.

    The NS-Gym adapter around :class:`~agent.online.OnlineAgent`: it reads the planning env, believes and
    anticipates the drift, unrolls it where that applies, and hands the online agent the params (or the
    unrolled model) to plan on; the online agent builds its searches through
    :func:`agent.planner.build_search`, keeps the stale Q per problem and α, asks for the α rule's sweeps
    (run here, in line) and seeds the decisions.
    """

    def __init__(self, spec: Any, options: AgentOptions) -> None:
        self.spec = spec
        self.adapter = spec.nsgym
        self.options = options
        self.tabular = spec.tabular
        self.max_steps = options.max_steps or self.adapter.max_steps
        # options left out are the best preset's: its search choice, and what it sets for drifting params
        choice = choose_search(spec, iteration_cap=options.iteration_cap, reuse=options.reuse)
        self.iteration_cap, self.reuse = choice.iteration_cap, choice.reuse
        self.drift = spec.preset().drift
        self.fixed_alpha = self.drift.alpha if options.alpha == "preset" else options.alpha
        self.leaf = options.leaf or self.drift.leaf
        gamma, unrolled = ((options.gamma, options.gamma) if options.gamma is not None
                           else (self.drift.gamma, self.drift.unrolled_gamma))
        self.choice = replace(choice, leaf=self.leaf, gamma=gamma)
        self.unrolled_choice = replace(self.choice, gamma=unrolled, leaf=options.leaf or self.drift.unrolled_leaf)
        base = spec.params_from_dict(self.adapter.defaults)
        n_cells = spec.make_model(base).tables.n_cells if self.tabular else 0
        self.unrollable = self.tabular and n_cells * (self.max_steps + 1) ** 2 <= UNROLL_MAX_KEYS
        self._models: OrderedDict[Any, Any] = OrderedDict()
        self._rounding: dict[Any, Any] = {}
        self._ahead_tables: OrderedDict[Any, list[Any]] = OrderedDict()
        self._read_cache: tuple[Any, Any] | None = None
        self.online = self._online(base)
        self._iterations_budget = Budget(iterations=options.iterations) if options.iterations is not None else None
        self.episode = -1
        self.decisions: deque[Decision] = deque(maxlen=DECISIONS_KEPT)
        self.sweeps: list[dict[str, Any]] = []
        self._new_episode()
        self._warm_sweep(base)
        self._warm_unrolled(base)
        decision_seed(options.seed, 0, 0)  # compiles the decision seed's hash outside any timed decision
        if not self.tabular:  # and a compiled drift estimate's numerics (its estimator is built in a decision)
            from agent.estimation.drift import ridged

            ridged.warm_up()

    # -- setup -------------------------------------------------------------------------------------

    def _online(self, base: Any) -> OnlineAgent:
        """The online agent on the ids' default problem: the drift's search (its leaf and discount), α fixed
        or swept by the :class:`AlphaRule` (on tabular models with a stale Q), models re-bound loosely
        (:class:`~agent.online.SearchCache`: a drift re-binds every step)."""
        o = self.options
        # a box action's search rolls out its stale policy at every α
        q_source = None if o.q is None or (self.fixed_alpha == 0.0 and self.spec.box is None) else o.q
        if q_source == "auto":
            q_source = "stale-vi" if self.tabular else "dqn"
        sweep = (o.alpha_rule.sweep_config(self.spec, self.max_steps)
                 if self.tabular and q_source is not None and self.fixed_alpha is None else None)
        config = None if o.max_depth is None else replace(self.spec.search_config, max_depth=o.max_depth)
        start = self.fixed_alpha if self.fixed_alpha is not None else o.alpha_rule.fixed
        return OnlineAgent(self.spec, self.choice, params=base, alpha=start, sweep=sweep,
                           resweep=o.alpha_rule.resweep(), seed=o.seed, q_source=q_source, max_steps=self.max_steps,
                           search_config=config, c=o.c, exact_rebind=False, remember=False, q_at_alpha_zero=False,
                           model=self._model(base))

    @property
    def search(self) -> Any:
        """The search the next decision runs."""
        return self.online.planner.search

    @property
    def alpha(self) -> float:
        """The α in force."""
        return self.online.alpha

    def _model(self, params: Any) -> Any:
        """The model at ``params`` with the episode's step limit, cached by params."""
        model = self._models.get(params)
        if model is None:
            model = self.spec.make_model(params, self.max_steps)
            self._models[params] = model
            if len(self._models) > MODEL_CACHE:
                self._models.popitem(last=False)
        else:
            self._models.move_to_end(params)
        return model

    def _new_episode(self) -> None:
        """Fresh per-episode state: the trend, the estimator, the α rule's reference and α."""
        self.episode += 1
        self.trend = TrendTracker(self.options.trend_window)
        self.estimator = None
        self._frozen: tuple[Any, dict[str, float]] | None = None
        self._prev: tuple[Any, int] | None = None
        self._t = -1
        self.online.new_episode(self.fixed_alpha if self.fixed_alpha is not None else self.options.alpha_rule.fixed)

    def _warm_unrolled(self, base: Any) -> None:
        """Build (and compile) the unrolled search of the ids' default problem, on params halfway along each
        drifting scalar (a bound leaf then allows for every outcome a drift can make possible), so that no
        timed decision compiles it."""
        if not self.unrollable or self.options.unroll is False:
            return
        mid = self.adapter.ahead(base, {k: -0.5 * v for k, v in self.adapter.scalars(base).items()}, 1.0)
        self.online.plan_on(self._unrolled(mid, {}, 0), choice=self.unrolled_choice)
        self.online.plan_on(self._model(base))

    def _warm_sweep(self, params: Any) -> None:
        """Compile what the first α sweep runs, outside any timed decision."""
        if self.online.sweep is not None:
            request = self.online.due_sweep()
            if request is not None:
                run_sweep(self.spec, request.warm_up(), self.online.q, self.online.searches)
            self.online.new_episode()

    # -- one decision ------------------------------------------------------------------------------

    def get_action(self, obs: Any, planning_env: Any) -> int | np.ndarray:
        """The action PA-MCTS takes at ``obs`` (NS-Gym's observation dict, or its state) given ``planning_env``."""
        from agent.envs.nsgym import env_time
        from agent.search.types import now

        start = now()
        raw = obs["state"] if isinstance(obs, Mapping) else obs

        t = env_time(planning_env)
        read = self._read(planning_env)
        if t <= self._t:  # a new episode (NS-Gym resets t)
            self._new_episode()
        state = seen = self.adapter.state(planning_env, raw)
        params, trend = self._believed(planning_env, read, state, t)
        unroll = self.informed(planning_env) if self.options.unroll is None else self.options.unroll
        if unroll and self.unrollable:
            from agent.models.unrolled import folded_q, unrolled_state

            model = self._unrolled(params, trend, t)
            n_cells = model.tables.n_cells // (self.max_steps + 1)
            self.online.plan_on(model, q=folded_q(self.online.qs(params), n_cells), choice=self.unrolled_choice)
            state = unrolled_state(state, n_cells)
        else:
            planned = self.adapter.ahead(params, trend, self.options.anticipate) if trend else params
            request = self.online.set_params(planned, model=self._model(planned), start=(state, t))
            if request is not None:
                self._sweep(request)
        decision = self.online.decide(state, self.episode, t, self._budget(start))
        self.decisions.append(decision)
        self._prev, self._t = (seen, decision.action), t  # the estimator's transition: the model's own state
        return decision.action.astype(np.float32) if self.spec.box is not None else int(decision.action)

    def _budget(self, start: float) -> Budget:
        """The search's budget: what is left of 90 % of ``budget_ms`` after reading, estimating and re-binding."""
        from agent.search.types import now

        ms = self.options.budget_ms
        if ms is None:
            return self._iterations_budget
        # 10 % kept for what follows the search and for a loaded machine's scheduling
        return Budget(iterations=self.options.iterations, ms=max(0.05 * ms, 0.9 * ms - (now() - start) * 1e3))

    def act(self, obs: Any, planning_env: Any = None, *args: Any, **kwargs: Any) -> int | np.ndarray:
        """ns_gym's ``base.Agent`` interface: the same as :meth:`get_action`."""
        if planning_env is None:
            raise ParamError("planning_env", "act(obs, planning_env) needs env.get_planning_env()")
        return self.get_action(obs, planning_env)

    def set_seed(self, seed: int) -> None:
        """Seed the decisions from the next episode on (the competition template's ``set_seed``; call it between
        episodes): the episodes after ``set_seed(s)`` play as those of a fresh agent with ``seed=s`` do."""
        if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
            raise ParamError("seed", f"{seed!r}: expected an integer")
        self.options = replace(self.options, seed=int(seed))
        self.online.seed = int(seed)
        self.episode = -1
        self._new_episode()

    def _read(self, planning_env: Any) -> Any:
        """The planning env's params (validated by the spec), cached while its raw values repeat."""
        raw = {**self.adapter.read(planning_env), **self.options.fixed}
        if self._read_cache is None or self._read_cache[0] != raw:
            self._read_cache = (raw, self.spec.params_from_dict(raw))
        return self._read_cache[1]

    def informed(self, planning_env: Any) -> bool:
        """Whether the planning env carries the current params (NS-Gym gives them with delta notification)."""
        if self.options.estimate == "always":
            return False
        if self.options.estimate == "never":
            return True
        return bool(getattr(planning_env, "delta_change_notification", False))

    def _believed(self, planning_env: Any, read: Any, state: Any, t: int) -> tuple[Any, dict[str, float]]:
        """The params the agent believes the world has now, and their trend per step (frozen, with no trend,
        from step ``freeze_after`` of the episode on)."""
        if self._frozen is None:
            params, trend = self._current_belief(planning_env, read, state, t)
            if self.options.freeze_after is None or t < self.options.freeze_after:
                return params, trend
            self._frozen = (params, {})
        return self._frozen

    def _current_belief(self, planning_env: Any, read: Any, state: Any, t: int) -> tuple[Any, dict[str, float]]:
        """The params the planning env or the drift estimate says the world has now, and their trend."""
        if self.informed(planning_env) or self.spec.drift_estimator is None:  # no estimator: what the env shows
            self.trend.add(t, self.adapter.scalars(read))
            return read, self.trend.trend()
        if self.estimator is None:
            from agent.envs import make_drift_estimator

            self.estimator = make_drift_estimator(self.spec.name, read, **dict(self.options.estimator))
        if self._prev is not None:
            self.estimator.observe(self._prev[0], self._prev[1], state)
        return self.estimator.params(), dict(self.estimator.trend())

    def _unrolled(self, params: Any, trend: Mapping[str, float], t: int) -> Any:
        """The model whose tables at each step ``τ ≥ t`` are those of ``params`` moved ``anticipate + τ - t``
        steps along ``trend`` (:mod:`agent.models.unrolled`); steps before ``t`` are never searched."""
        from agent.models.unrolled import unrolled_model

        key = (params, tuple(sorted((name, round(v, 6)) for name, v in trend.items())))
        ahead = self._ahead_tables.get(key)
        if ahead is None:  # the tables 0, 1, 2, ... steps on; NS-Gym's schedules repeat them every episode
            k = self.options.anticipate
            base = self.spec.stationary_params(params)
            ahead = [self._model(self._rounded(self.adapter.ahead(params, trend, k + j), base)).tables
                     for j in range(self.max_steps)]
            self._ahead_tables[key] = ahead
            if len(self._ahead_tables) > MODEL_CACHE:
                self._ahead_tables.popitem(last=False)
        steps = ahead[: self.max_steps - t]
        return unrolled_model(self._model(params), [steps[0]] * t + steps)

    def _rounded(self, params: Any, base: Any) -> Any:
        """``params`` (of the problem ``base``) whose drifting scalars round to 1e-3 as those of params already
        modelled: those params (so that drifted models are built once)."""
        key = (base, tuple(round(v, 3) for v in self.adapter.scalars(params).values()))
        seen = self._rounding.get(key)
        if seen is None:
            self._rounding[key] = seen = params
        return seen

    def _sweep(self, request: SweepRequest) -> None:
        """Run the α rule's sweep in line (from the state and step it was asked at) and put its α in force."""
        from agent.search.types import now

        start = now()
        result = run_sweep(self.spec, request, self.online.q, self.online.searches)
        self.online.alpha_selected(request, result)
        self.sweeps.append({"episode": self.episode, "t": request.start[1], "alpha": self.alpha,
                            "ms": (now() - start) * 1e3})


def get_agent(env_id: str, **options: Any) -> NSGymAgent:
    """A warmed-up PA-MCTS agent for NS-Gym's ``env_id`` (``"FrozenLake-v1"``, ``"CartPole-v1"``).

    ``options`` are :class:`AgentOptions` fields; an unknown one raises :class:`ParamError` naming it.
    The returned agent is registered as an ``ns_gym.base.Agent`` where ns_gym is installed, and is an
    instance of the AAMAS 2026 competition template's ``AAMAS_Comp.base_agent.ModelBasedAgent`` where that
    package is importable (so the template's evaluator calls its ``validate_and_get_action(obs, planning_env)``).
    """
    fields = {f.name for f in dataclasses.fields(AgentOptions)}
    for key in options:
        if key not in fields:
            raise ParamError(key, f"unknown option; accepted: {', '.join(sorted(fields))}")
    _register_base_agent()
    return agent_class()(spec_for(env_id), AgentOptions(**options))


@functools.cache
def agent_class() -> type[NSGymAgent]:
    """:class:`NSGymAgent`, or where the competition template's ``AAMAS_Comp`` is importable, its subclass that is
    also an ``AAMAS_Comp.base_agent.ModelBasedAgent`` (our ``get_action`` and ``act``, the template's
    ``validate_and_get_action``): the template's evaluator treats anything else as model-free."""
    try:
        from AAMAS_Comp.base_agent import ModelBasedAgent
    except ImportError:
        return NSGymAgent
    return type("PAMCTSModelBasedAgent", (NSGymAgent, ModelBasedAgent), {"__module__": __name__,
                "__doc__": f"{NSGymAgent.__doc__}\n\n    Also the competition template's ``ModelBasedAgent``."})


def _register_base_agent() -> None:
    try:
        from ns_gym.base import Agent
    except ImportError:  # ns_gym is an optional extra; the agent works without the registration
        return
    Agent.register(NSGymAgent)


__all__ = ["AgentOptions", "AlphaRule", "NSGymAgent", "TrendTracker", "agent_class", "env_ids", "get_agent", "spec_for",
           "with_limit"]
