"""What one environment is to the rest of the code: an :class:`EnvSpec`.

A spec owns every fact about an environment that the CLI, the experiments and the nodes need: how
``--set KEY=VALUE`` strings become a validated params value, the generative model and the world
built from it, the search and its defaults, the codec between the world's wire observation and the
planning state, the keys of the paper's noise model, the transition estimator, and where the stale
Q comes from. Only the factories named here know the environment; everything else looks it up.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache, cached_property
from typing import Any

import numpy as np

from agent.models.base import Model, ParamError, check_max_steps, parse_number, with_limit
from agent.models.tabular import TabularState
from agent.search.types import SearchConfig


@dataclass(frozen=True)
class StaleQSpec:
    """Where the stale Q of an environment comes from.

    ``encoding`` names the network input (recorded in checkpoint sidecars): ``"onehot-cell"`` for
    tabular models, anything else means ``encoder(params)`` maps a planning state to a vector of
    ``obs_dim(params)`` floats. ``dqn`` holds the DDQN training settings (:class:`DQNConfig`
    fields). ``checkpoint``: the stale Q's checkpoint — a path (a package ships its own), or the name
    of one shipped in ``agent/checkpoints/`` (``dqn_<name>.pt``); None: none (tabular models then use
    value iteration on the stationary model).
    """

    encoding: str = "onehot-cell"
    encoder: Callable[[Any], Callable[[Any], np.ndarray]] | None = None
    obs_dim: Callable[[Any], int] | None = None
    dqn: Mapping[str, Any] = field(default_factory=dict)
    checkpoint: str | None = None


@dataclass(frozen=True)
class AlphaZeroSpec:
    """The AlphaZero baseline's settings for an environment (:mod:`agent.policies.alphazero`).

    ``encoding`` names the network input (recorded in checkpoint sidecars): ``"onehot-cell"`` is a
    one-hot of a tabular model's cell (``obs_dim`` None: the tables' cell count); otherwise
    ``encoder(params)`` maps a planning state to ``obs_dim`` floats, divided by ``obs_scale``, and
    ``fields`` / ``source`` describe them in the sidecar. ``hidden``: the default hidden layers;
    ``value_scale``: the value head predicts the discounted return divided by it. ``train``:
    :class:`~agent.policies.alphazero.TrainConfig` fields over its defaults (the shipped checkpoints
    were trained with these); ``eval_episodes``: the final evaluation of ``pamcts train alphazero``.
    ``deterministic``: whether every transition has one outcome (None: read from the tables; False
    without). ``exploring_start(model, rng)``: a start state of self-play's exploring starts (None: a
    random live cell of the tables, else the model's initial state).
    """

    encoding: str = "onehot-cell"
    encoder: Callable[[Any], Callable[[Any], np.ndarray]] | None = None
    obs_dim: int | None = None
    obs_scale: tuple[float, ...] = ()
    fields: tuple[str, ...] = ()
    source: str = "model state"
    hidden: tuple[int, ...] = (32,) * 5
    value_scale: float = 1.0
    train: Mapping[str, Any] = field(default_factory=dict)
    eval_episodes: int = 30
    deterministic: bool | None = None
    exploring_start: Callable[[Any, np.random.Generator], Any] | None = None


PRESETS = ("best", "paper")


@dataclass(frozen=True)
class DriftPreset:
    """How a preset plans where the params move at every step and the planner is told each move (NS-Gym's
    schedules, :mod:`agent.nsgym`): the search's discount on the params of the coming step (``gamma``) and on
    tables unrolled along the trend (``unrolled_gamma``), the Bellman search's leaf on each (``leaf``,
    ``unrolled_leaf``), and α.

    Measured on NS-Gym's lakes (docs/nsgym.md): 0.99 breaks the ties with stalling and 0.995 keeps a converged
    search on the unrolled tables patient; α = 0, the stale Q measured no better than none on NS-Gym's drifts.
    Leaves: the ``"bound"`` on the coming step's params, because the exact leaf is a backward pass over the
    tables at every re-bind (on the 1000-step cliff 14 ms decisions at 100 iterations, over 20 ms at a 20 ms
    budget, for the same returns). The exact ``"discounted"`` leaf on unrolled tables, where a search reads only
    each step's own cells, so its pass costs one pass over the steps (:func:`agent.search.leaves.
    unrolled_discounted_values`): there the optimistic bound was not refuted in NS-Gym's 100 iterations where
    rewards can be negative (the Bridge, full notification: −0.670 ± 0.074 against 0.160 ± 0.099 with the exact
    leaf, 100 episodes; the lake 0.900 ± 0.030 and 0.910 ± 0.029).
    """

    gamma: float = 0.99
    unrolled_gamma: float = 0.995
    leaf: str = "bound"
    unrolled_leaf: str = "discounted"
    alpha: float | None = 0.0


@dataclass(frozen=True)
class Preset:
    """A named configuration of the search and the α sweep: what the options a user leaves out mean.

    ``backup``: ``"mean"`` (averaged rollout returns, the paper's) or ``"bellman"`` (Bellman backups over
    a tabular model's tables); ``reuse``: the Bellman search keeps its graph between the decisions of
    one episode; ``gamma``: the search's discount (None: the spec's ``search_config``); ``leaf``: the Bellman
    search's leaf estimate (:data:`agent.search.dp.LEAVES`); ``sweep_score``:
    how the α sweep scores α (``agent.alpha.SCORES``; ``"auto"``: exactly on the tables of a tabular
    model, by the reward weighted with the model's margin where it has one, else by episode returns).
    ``sweep_grid`` / ``sweep_iterations`` / ``sweep_episodes`` / ``sweep_horizon``: the sweep's α grid,
    iterations per decision, episodes per round and horizon where a command is not given them (None:
    the command's own defaults; a horizon of :data:`WHOLE_EPISODE`: each episode is played to the run's step
    limit). ``sweep_ties``: how the sweep picks among α its episodes cannot tell apart
    (:data:`agent.alpha.TIE_RULES`: ``"best"``, the best mean, ties to the larger α, the paper's; ``"smallest"``,
    the smallest α not clearly worse than the best). ``iteration_cap``: under a time budget alone, a decision's
    search also stops after this many iterations (None: only the clock stops it); a budget given in iterations
    is kept as given. ``alpha``: the α PA-MCTS mixes with when a command is given none (None: swept on the
    setting first; ``--alpha auto`` always sweeps). ``drift``: what changes where the params move at every
    step (:class:`DriftPreset`; the NS-Gym agent).
    """

    backup: str = "mean"
    reuse: bool = False
    gamma: float | None = None
    leaf: str = "bound"
    sweep_score: str = "episodes"
    sweep_grid: tuple[float, ...] | None = None
    sweep_iterations: int | None = None
    sweep_episodes: int | None = None
    sweep_horizon: int | None = None
    sweep_ties: str = "best"
    iteration_cap: int | None = None
    alpha: float | None = None
    drift: DriftPreset = DriftPreset()


#: The paper's faithful algorithm: UCT with averaged rollout returns, a fresh tree at every decision, the
#: discount of the stale Q, α scored by the returns of simulated episodes.
PAPER = Preset()
#: A sweep horizon that plays every simulated episode to the run's step limit.
WHOLE_EPISODE = 1_000_000
#: The discount of the tabular preset: the run's own undiscounted objective, but for a wait costing 1e-5 of the
#: value a step, so that among moves of the same success the search takes the shorter way (with γ = 1 every
#: move of a deterministic map ties, and the agent waits until the step limit binds). The policy it converges
#: to is within 1e-5 x the step limit of the undiscounted optimum (measured: 0.99994 of it or more).
PATIENT_GAMMA = 1.0 - 1e-5
#: The best configuration measured on tabular models, on the generated quality suite (docs/defaults.md): Bellman
#: backups of the return over the run's own step limit at :data:`PATIENT_GAMMA`, leaves started from the exact
#: optimal value of that same problem (so a decision is exact at any budget and more iterations change
#: nothing), the graph kept within an episode; α = 0 unless one is given (the exact sweep picks it on every
#: cell of the generated suite, and episode sweeps measured below it); a sweep asked for scores every α by the
#: exact expected return of its policy over the whole episode on the tables (the exact leaf makes that policy
#: known at every cell and step), a tie going to the smallest α.
TABULAR_BEST = Preset(backup="bellman", reuse=True, gamma=PATIENT_GAMMA, leaf="discounted", sweep_score="exact",
                      sweep_horizon=WHOLE_EPISODE, sweep_ties="smallest", alpha=0.0)
#: The best configuration measured on the other models: the paper's search, α scored with the margin.
MODEL_BEST = Preset(sweep_score="auto")


def number_params(cls: type, sets: Mapping[str, str]) -> Any:
    """``cls(**{key: number})`` from ``--set`` strings (fractions like ``19/30`` are exact)."""
    values = {}
    for key, text in sets.items():
        try:
            values[key] = parse_number(text)
        except (ValueError, ZeroDivisionError):
            raise ParamError(key, f"expected a number, got {text!r}") from None
    return cls(**values)


@cache
def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


def dataclass_from_dict(cls: type, env: str, data: Mapping[str, Any]) -> Any:
    """Rebuild a params dataclass of numbers from its ``to_dict()`` form, naming any bad field."""
    names = _field_names(cls)
    unknown = set(data) - names
    if unknown:
        raise ParamError(sorted(unknown)[0], f"unknown field for {env}; accepted: {', '.join(sorted(names))}")
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ParamError(k, f"expected a number, got {v!r}")
    return cls(**data)


def model_vector(model: Any, world: Any) -> list[float]:
    """The default wire observation: the model's ``state_vector`` of the world's planning state."""
    return [float(v) for v in model.state_vector(world.model_state())]


def cell_state(model: Any, observation: Sequence[float], step: int) -> TabularState:
    """The default decoder of a tabular model: one cell index inside the model's tables."""
    n_cells = model.tables.n_cells
    cell = observation[0] if len(observation) == 1 else None
    if cell is None or cell != int(cell) or not 0 <= cell < n_cells:
        raise ValueError(f"observation: {model.name} needs one cell index in [0, {n_cells}), got "
                         f"{list(observation[:4])}")
    return TabularState(int(cell), int(step))


@dataclass(frozen=True)
class WireCodec:
    """How an environment's states travel on the wire (the ``State`` message) and back to planning states.

    * ``encode_observation(model, world)`` / ``decode_observation(model, observation, step)``: the
      observation (defaults: the model's ``state_vector``; a tabular cell). Without a decoder a
      non-tabular environment cannot be planned by the daemon.
    * ``encode_snapshot(model, world)`` / ``decode_snapshot(model, snapshot, step)``: for an environment
      whose observation does not determine the planning state, the world's state as a flat list of
      numbers (the ``State`` message's ``snapshot``) and back; the agent then plans from it.
    """

    encode_observation: Callable[[Any, Any], list[float]] = model_vector
    decode_observation: Callable[[Any, Sequence[float], int], Any] | None = None
    encode_snapshot: Callable[[Any, Any], list[float]] | None = None
    decode_snapshot: Callable[[Any, Sequence[float], int], Any] | None = None


@dataclass(frozen=True)
class EstimationSpec:
    """How the change detector estimates an environment's params.

    * ``noise_keys``: ``{key: (lo, hi)}`` the paper's noise model may perturb (clipped into the
      range); ``perturb(params, values)`` rebuilds params from noisy values (default: replace).
    * ``estimator(params, **options)``: a transition estimator (``agent.estimation``), or None.
    * ``drift_estimator(params, **options)``: an estimator of parameters that drift every step
      (:mod:`agent.estimation.drift`), or None.
    * ``example_sigma``: a representative noise-model σ, what ``pamcts demo`` perceives.
    """

    noise_keys: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    perturb: Callable[[Any, Mapping[str, float]], Any] | None = None
    estimator: Callable[..., Any] | None = None
    drift_estimator: Callable[..., Any] | None = None
    example_sigma: Mapping[str, float] = field(default_factory=dict)


WIRE_FIELDS = tuple(f.name for f in dataclasses.fields(WireCodec))
ESTIMATION_FIELDS = tuple(f.name for f in dataclasses.fields(EstimationSpec))


@dataclass(frozen=True, init=False)
class EnvSpec:
    """One registered environment. Only ``name``, ``set_keys``, ``params`` and ``model`` are required.

    * ``params(sets)``: a validated params value from ``--set`` strings (``{}``: the stationary one).
    * ``model(params)``: a :class:`~agent.models.base.Model`; a model with transition ``tables``
      (:class:`~agent.models.tabular.Tables`) gets the compiled UCT, the Bellman search and the
      exact α sweep on the tables.
    * ``world(params)``: the world the simulator and ``evaluate`` play in (``reset``, ``step``,
      ``set_params``, ``model_state``, ``t``); None: episodes are played in the model itself
      (:class:`~agent.worlds.model_world.ModelWorld`).
    * ``search(model, config)``: the search to use (default: compiled UCT where the model has a
      kernel, else the plain-Python reference UCT); ``search_config``: its defaults.
    * ``wire``: how its states travel on the wire (:class:`WireCodec`).
    * ``estimation``: how the change detector estimates its params (:class:`EstimationSpec`).
    * The fields of both groups may also be given flat, as keywords (``decode_observation=...``,
      ``noise_keys=...``), and read flat (``spec.decode_observation``), as before the groups.
    * ``exclusive_sets``: groups of ``--set`` keys that replace each other when a change is applied.
    * ``stationary(params)``: the params the stale Q is learned on for a problem played at ``params``
      (default: the stationary params; FrozenLake keeps the map and resets the slip).
    * ``fixed_keys``: ``--set`` keys that define the problem for a whole run (a map, a grid size):
      every node is started with them, and a change may not set them.
    * ``example_change``: a representative change (``--set`` strings), what ``pamcts demo`` injects.
    * ``alphazero``: the AlphaZero baseline's settings (:class:`AlphaZeroSpec`); None: not available.
    * ``best``: the :class:`Preset` that options left out mean (None: :data:`TABULAR_BEST` for a model with
      tables, else :data:`MODEL_BEST`); ``"paper"`` is always :data:`PAPER`.
    * ``nsgym``: how NS-Gym's wrapped env reads into it (:class:`~agent.envs.nsgym.NSGymSpec`); None: not wrapped.
    * ``box``: for an environment whose action is a box of floats, its stale policy and search
      (:class:`~agent.envs.continuous.BoxSpec`, made by :func:`~agent.envs.continuous.box_spec`); None: discrete.
    """

    name: str
    set_keys: tuple[str, ...]
    params: Callable[[Mapping[str, str]], Any]
    model: Callable[[Any], Model]
    summary: str = ""
    world: Callable[[Any], Any] | None = None
    from_dict: Callable[[Mapping[str, Any]], Any] | None = None
    search_config: SearchConfig = SearchConfig()
    search: Callable[[Any, SearchConfig], Any] | None = None
    wire: WireCodec = WireCodec()
    estimation: EstimationSpec = EstimationSpec()
    exclusive_sets: tuple[frozenset[str], ...] = ()
    stale_q: StaleQSpec = StaleQSpec()
    stationary: Callable[[Any], Any] | None = None
    fixed_keys: tuple[str, ...] = ()
    example_change: Mapping[str, str] = field(default_factory=dict)
    alphazero: AlphaZeroSpec | None = None
    best: Preset | None = None
    nsgym: Any = None
    box: Any = None

    def __init__(self, name: str, set_keys: tuple[str, ...], params: Callable[[Mapping[str, str]], Any],
                 model: Callable[[Any], Model], *, summary: str = "", world: Callable[[Any], Any] | None = None,
                 from_dict: Callable[[Mapping[str, Any]], Any] | None = None,
                 search_config: SearchConfig | None = None, search: Callable[[Any, SearchConfig], Any] | None = None,
                 wire: WireCodec | None = None, estimation: EstimationSpec | None = None,
                 exclusive_sets: tuple[frozenset[str], ...] = (), stale_q: StaleQSpec | None = None,
                 stationary: Callable[[Any], Any] | None = None, fixed_keys: tuple[str, ...] = (),
                 example_change: Mapping[str, str] | None = None, alphazero: AlphaZeroSpec | None = None,
                 best: Preset | None = None, nsgym: Any = None, box: Any = None, **flat: Any) -> None:
        """The fields, the groups' ones also accepted flat (a flat one given changes its group's)."""
        unknown = sorted(set(flat) - set(WIRE_FIELDS) - set(ESTIMATION_FIELDS))
        if unknown:
            raise TypeError(f"EnvSpec() got an unexpected keyword argument {unknown[0]!r}")
        wire = dataclasses.replace(wire or WireCodec(), **{k: v for k, v in flat.items() if k in WIRE_FIELDS})
        estimation = dataclasses.replace(estimation or EstimationSpec(),
                                         **{k: v for k, v in flat.items() if k in ESTIMATION_FIELDS})
        values = {"name": name, "set_keys": set_keys, "params": params, "model": model, "summary": summary,
                  "world": world, "from_dict": from_dict, "search_config": search_config or SearchConfig(),
                  "search": search, "wire": wire, "estimation": estimation, "exclusive_sets": exclusive_sets,
                  "stale_q": stale_q or StaleQSpec(),
                  "stationary": stationary, "fixed_keys": fixed_keys, "example_change": dict(example_change or {}),
                  "alphazero": alphazero, "best": best, "nsgym": nsgym, "box": box}
        for key, value in values.items():
            object.__setattr__(self, key, value)
        if not self.name or not self.name.replace("_", "").replace("-", "").isalnum():
            raise ParamError("name", f"{self.name!r}: an environment name is letters, digits, '-' and '_'")

    # -- the groups' fields, read flat ------------------------------------------------------------

    encode_observation = property(lambda self: self.wire.encode_observation)
    decode_observation = property(lambda self: self.wire.decode_observation)
    encode_snapshot = property(lambda self: self.wire.encode_snapshot)
    decode_snapshot = property(lambda self: self.wire.decode_snapshot)
    noise_keys = property(lambda self: self.estimation.noise_keys)
    perturb = property(lambda self: self.estimation.perturb)
    estimator = property(lambda self: self.estimation.estimator)
    drift_estimator = property(lambda self: self.estimation.drift_estimator)
    example_sigma = property(lambda self: self.estimation.example_sigma)

    # -- params -----------------------------------------------------------------------------------

    def make_params(self, sets: Mapping[str, str] | None = None) -> Any:
        """A validated params value from ``--set`` strings; an unknown key raises naming it."""
        sets = dict(sets or {})
        for key in sets:
            if key not in self.set_keys:
                raise ParamError(key, f"unknown key for {self.name}; accepted: {', '.join(self.set_keys)}")
        return self.params(sets)

    def default_params(self) -> Any:
        """The stationary (training) parameters (one value, built once: params are immutable)."""
        return self._default_params

    @cached_property
    def _default_params(self) -> Any:
        return self.make_params({})

    def stationary_params(self, params: Any = None) -> Any:
        """The params before any change for a problem played at ``params`` (what the stale Q knows)."""
        if params is None or self.stationary is None:
            return self.default_params()
        return self.stationary(params)

    def params_from_dict(self, data: Any) -> Any:
        """Rebuild and validate params from their ``to_dict()`` form (the wire, result files)."""
        if not isinstance(data, Mapping):
            raise ParamError("params", f"expected an object, got {type(data).__name__}")
        if self.from_dict is not None:
            return self.from_dict(data)
        return dataclass_from_dict(type(self.default_params()), self.name, data)

    def check_change(self, sets: Mapping[str, str]) -> Any:
        """Validate the ``--set`` strings of a change (not a fixed key); the params they give alone."""
        free = ", ".join(k for k in self.set_keys if k not in self.fixed_keys)
        for key in sets:
            if key in self.fixed_keys:
                raise ParamError(key, f"fixed for a run of {self.name} (give it to every node with --set at start); "
                                      f"a change may set: {free}")
        return self.make_params(sets)

    def merge_sets(self, current: Mapping[str, str], new: Mapping[str, str]) -> dict[str, str]:
        """The ``--set`` strings in force after a change's ``new`` ones are applied on ``current``."""
        merged = dict(current)
        for group in self.exclusive_sets:
            if group & set(new):
                for key in group:
                    merged.pop(key, None)
        merged.update(new)
        return merged

    # -- model and search -------------------------------------------------------------------------

    def preset(self, name: str = "best") -> Preset:
        """The configuration named ``name``: ``"best"`` (the default of every command) or ``"paper"``."""
        if name == "paper":
            return PAPER
        if name != "best":
            raise ParamError("preset", f"{name!r}; accepted: {', '.join(PRESETS)}")
        if self.best is not None:
            return self.best
        return TABULAR_BEST if self.tabular else MODEL_BEST

    @cached_property
    def tabular(self) -> bool:
        """Whether the model provides transition tables (compiled UCT, Bellman search, exact sweeps); a box action's
        never does (its model is not built to say so: a MuJoCo one needs an optional package)."""
        if self.box is not None:
            return False
        return getattr(self.model(self.default_params()), "tables", None) is not None

    def make_model(self, params: Any = None, max_steps: int | None = None) -> Any:
        """The model bound to ``params`` (default: the stationary ones), its episodes ending after ``max_steps``
        moves (None: the model's own limit)."""
        return with_limit(self.model(self.default_params() if params is None else params), max_steps)

    def make_search(self, params: Any = None, config: SearchConfig | None = None,
                    max_steps: int | None = None) -> Any:
        """The fastest search for this environment on ``params``, with ``config`` (default: the spec's), for
        episodes of ``max_steps`` moves (None: the model's own limit)."""
        return self.search_on(self.make_model(params, max_steps), config)

    def search_on(self, model: Any, config: SearchConfig | None = None) -> Any:
        """The fastest search for this environment on ``model`` (one of this spec's models), with ``config``
        (default: the spec's)."""
        config = config or self.search_config
        if self.search is not None:
            return self.search(model, config)
        return default_search(model, config)

    def make_world(self, params: Any = None, max_steps: int | None = None) -> Any:
        """The world with ``params`` (default: the stationary ones); ``max_steps``: the run's step limit, set
        through the world's ``set_limit`` where it has one (a caller's loop ends the episode there otherwise)."""
        params = self.default_params() if params is None else params
        if self.world is None:  # episodes are played in the model itself
            from agent.worlds.model_world import ModelWorld

            world = ModelWorld(self.model, params)
        else:
            world = self.world(params)
        if max_steps is not None and hasattr(world, "set_limit"):
            world.set_limit(check_max_steps(max_steps))
        return world

    def snapshot(self, model: Any, world: Any) -> list[float] | None:
        """The world's planning state for the wire, where the observation does not carry it (else None)."""
        return None if self.wire.encode_snapshot is None else self.wire.encode_snapshot(model, world)

    def decode(self, model: Any, observation: Sequence[float], step: int,
               snapshot: Sequence[float] | None = None) -> Any:
        """The planning state a wire observation (and snapshot) stands for; ValueError when it cannot be one."""
        wire = self.wire
        if wire.decode_snapshot is not None:
            if snapshot is None:
                raise ValueError(f"snapshot: {self.name} is planned from the world's snapshot; this state has none")
            return wire.decode_snapshot(model, snapshot, step)
        if wire.decode_observation is not None:
            return wire.decode_observation(model, observation, step)
        if getattr(model, "tables", None) is not None:
            return cell_state(model, observation, step)
        raise ValueError(f"env: {self.name} has no decoder from the wire observation to a planning state")

    @property
    def plannable_from_wire(self) -> bool:
        """Whether the agent node can plan from the simulator's observation."""
        return self.wire.decode_observation is not None or self.wire.decode_snapshot is not None or self.tabular

    # -- noise and estimation ---------------------------------------------------------------------

    def noisy(self, true: Any, values: Mapping[str, float]) -> Any:
        """``true`` with the noise model's ``values`` (already clipped) put in."""
        if self.estimation.perturb is not None:
            return self.estimation.perturb(true, values)
        return dataclasses.replace(true, **values)


def step_limit(world: Any, default: int) -> int:
    """The step at which ``world`` ends an episode: its ``limit`` (the run's, set by ``set_limit``), else the
    ``TimeLimit`` among the wrappers of its gymnasium ``env``, else ``default`` (the model's own limit)."""
    limit = getattr(world, "limit", None)
    if limit is not None:
        return int(limit)
    env = getattr(world, "env", None)
    while env is not None:
        steps = getattr(env, "_max_episode_steps", None)  # gymnasium's TimeLimit
        if isinstance(steps, int):
            return steps
        env = getattr(env, "env", None)
    return int(default)


def default_search(model: Any, config: SearchConfig) -> Any:
    """Compiled UCT where a kernel exists for ``model`` (tables, CartPole, a compiled model), else the
    reference UCT."""
    from agent.models.compiled import CompiledModel
    from agent.search.uct import UCTSearch, has_kernel

    if isinstance(model, CompiledModel):
        from agent.search.compiled import CompiledUCT

        return CompiledUCT(model, config)

    if has_kernel(model):
        return UCTSearch(model, config)
    from agent.search.reference import ReferenceSearch

    return ReferenceSearch(model, config)


__all__ = ["ESTIMATION_FIELDS", "MODEL_BEST", "PAPER", "PATIENT_GAMMA", "PRESETS", "TABULAR_BEST", "WHOLE_EPISODE",
           "WIRE_FIELDS", "AlphaZeroSpec", "DriftPreset", "EnvSpec", "EstimationSpec", "Preset", "StaleQSpec",
           "WireCodec", "cell_state", "dataclass_from_dict", "default_search", "model_vector", "number_params",
           "step_limit"]
