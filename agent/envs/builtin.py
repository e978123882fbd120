"""The built-in environments as registered specs: the paper's four (CartPole, FrozenLake, Cliff, LunarLander),
gymnasium's Cliff as NS-Gym wraps it, Acrobot and MountainCar (:mod:`agent.envs.control`), and Pendulum with a
box action (:mod:`agent.envs.continuous`).

They are found through the ``pamcts.envs`` entry-point group of this package, exactly as a user's
package is found; everything these environments need beyond their model is here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agent.envs import continuous, control, nsgym
from agent.envs.spec import AlphaZeroSpec, EnvSpec, EstimationSpec, Preset, StaleQSpec, WireCodec, number_params
from agent.models.base import GAMMA, ParamError, parse_number
from agent.models.cartpole import CartPoleModel, CartPoleParams, CartPoleState
from agent.models.cliffwalking import CliffParams
from agent.models.cliffwalking import make_model as cliff_model
from agent.models.frozenlake import FrozenLakeParams
from agent.models.frozenlake import make_model as lake_model
from agent.search.types import SearchConfig

# -- CartPole ----------------------------------------------------------------------------------------


def _cartpole_world(params: CartPoleParams) -> Any:
    from agent.worlds.classic import CartPoleWorld

    return CartPoleWorld(params)


def _cartpole_decode(model: Any, observation: Sequence[float], step: int) -> CartPoleState:
    if len(observation) != 4:
        raise ValueError(f"observation: cartpole needs 4 values, got {len(observation)}")
    return CartPoleState(*observation)


def _cartpole_estimator(params: CartPoleParams, **options: Any) -> Any:
    from agent.estimation.estimators import CartPoleEstimator

    return CartPoleEstimator(params, **options)


def _cartpole_drift(params: CartPoleParams, **options: Any) -> Any:
    from agent.estimation.drift import CartPoleDrift

    return CartPoleDrift(params, **options)


def _state_encoder(params: Any) -> Any:
    return lambda s: np.array(s, dtype=np.float64)


def _cartpole_exploring_start(model: Any, rng: np.random.Generator) -> CartPoleState:
    """Each component uniform in a box well inside the termination bounds (x ±1.5, x_dot ±1, theta ±0.1,
    theta_dot ±0.5)."""
    hi = np.array([1.5, 1.0, 0.1, 0.5])
    return CartPoleState(*(float(v) for v in rng.uniform(-hi, hi)))


CARTPOLE = EnvSpec(
    name="cartpole",
    summary="CartPole-v1 with the paper's 2500-step limit; gravity, masses, length, force and tau change",
    set_keys=("gravity", "masspole", "masscart", "length", "force_mag", "tau"),
    params=lambda sets: number_params(CartPoleParams, sets),
    model=CartPoleModel,
    world=_cartpole_world,
    search_config=SearchConfig(c=50.0),  # the paper's c: discounted returns reach ~100
    # α scored by the margin; under a time budget a decision searches at most 300 iterations, Table 1's
    # defaults column: at gravity 50, α = 0.9 held 2500 steps at 25-3000 iterations and fell at 10000-11000
    # (a 20 ms budget); docs/defaults.md
    best=Preset(sweep_score="auto", iteration_cap=300),
    wire=WireCodec(
        decode_observation=_cartpole_decode,
    ),
    estimation=EstimationSpec(
        noise_keys={"gravity": (1e-3, 1e4), "masspole": (1e-4, 1e4), "masscart": (1e-4, 1e4), "length": (1e-4, 1e3)},
        estimator=_cartpole_estimator,
        drift_estimator=_cartpole_drift,
        example_sigma={"gravity": 0.5},
    ),
    example_change={"gravity": "50"},
    stale_q=StaleQSpec(
        encoding="cartpole-state4", encoder=_state_encoder, obs_dim=lambda params: 4, checkpoint="cartpole",
        dqn=dict(hidden=(64, 64), steps=100_000, lr=1e-3, batch_size=64, buffer_size=100_000, learning_starts=1_000,
                 train_every=4, gradient_steps=2, target_every=500, eps_end=0.02, eps_fraction=0.15,
                 eval_every=5_000, eval_episodes=10, target_return=2500.0)),
    alphazero=AlphaZeroSpec(
        encoding="cartpole-state4-scaled", encoder=_state_encoder, obs_dim=4,
        obs_scale=(2.4, 3.0, 0.2095, 3.5),  # x / 2.4, x_dot / 3, theta / 0.21, theta_dot / 3.5: roughly [-1, 1]
        fields=("x", "x_dot", "theta", "theta_dot"), hidden=(64,) * 5,
        value_scale=round(1.0 / (1.0 - GAMMA), 9),  # 100 (1/(1-γ) is 99.99999999999991 in floating point)
        deterministic=True, exploring_start=_cartpole_exploring_start, eval_episodes=10,  # 2500 decisions each
        train=dict(iterations=20, episodes_per_iter=2, simulations=50, max_episode_steps=500, temperature_moves=20,
                   grad_steps_per_iter=150, dirichlet_alpha=1.0)),
    nsgym=nsgym.CARTPOLE,
)


# -- FrozenLake --------------------------------------------------------------------------------------

#: FrozenLake-v1's named maps, usable as ``--set map=4x4`` / ``map=8x8``.
NAMED_MAPS = {
    "3x3": ("SHF", "FFF", "HFG"),
    "4x4": ("SFFF", "FHFH", "FFFH", "HFFG"),
    "8x8": ("SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG"),
}


def lake_params(sets: Mapping[str, str]) -> FrozenLakeParams:
    """FrozenLake params from ``map`` (rows joined by ``/``, or a named map), ``p`` or ``slip``."""
    text = sets.get("map")
    desc = NAMED_MAPS.get(text) or tuple(text.split("/")) if text else FrozenLakeParams().desc
    if "p" in sets and "slip" in sets:
        raise ParamError("slip", "give either p or slip, not both")
    if "slip" in sets:
        try:
            slip = tuple(parse_number(x) for x in sets["slip"].split(","))
        except (ValueError, ZeroDivisionError):
            raise ParamError("slip", f"expected P,Q1,Q2 numbers, got {sets['slip']!r}") from None
        return FrozenLakeParams(desc=desc, slip=slip)
    if "p" in sets:
        try:
            p = parse_number(sets["p"])
        except (ValueError, ZeroDivisionError):
            raise ParamError("p", f"expected a number, got {sets['p']!r}") from None
        return FrozenLakeParams.from_p(p, desc=desc)
    return FrozenLakeParams(desc=desc)


def lake_from_dict(data: Mapping[str, Any]) -> FrozenLakeParams:
    unknown = set(data) - {"map", "slip"}
    if unknown:
        raise ParamError(sorted(unknown)[0], "unknown field for frozenlake; accepted: map, slip")
    base = FrozenLakeParams()
    desc = data.get("map", list(base.desc))
    slip = data.get("slip", list(base.slip))
    if not isinstance(desc, list | tuple):
        raise ParamError("map", "expected a list of row strings")
    if not isinstance(slip, list | tuple):
        raise ParamError("slip", "expected a list of 3 probabilities")
    return FrozenLakeParams(desc=tuple(desc), slip=tuple(slip))


def _lake_world(params: FrozenLakeParams) -> Any:
    from agent.worlds.classic import FrozenLakeWorld

    return FrozenLakeWorld(params)


def tabular_estimator(slots: str, model_of: Any) -> Any:
    """The estimator factory of a tabular env: slip probabilities fitted on ``model_of(params)``'s tables,
    with the :class:`~agent.estimation.estimators.SlotModel` named ``slots`` (imported when first used)."""

    def make(params: Any, **options: Any) -> Any:
        from agent.estimation import estimators

        return estimators.TabularEstimator(params, getattr(estimators, slots), model_of(params).tables, **options)

    return make


def tabular_drift(slots: str, model_of: Any) -> Any:
    """The drift estimator factory of a tabular env: the :class:`~agent.estimation.drift.DriftSlots` named
    ``slots`` on ``model_of(params)``'s tables."""

    def make(params: Any, **options: Any) -> Any:
        from agent.estimation import drift

        return drift.TabularDrift(params, getattr(drift, slots), model_of(params).tables, **options)

    return make


FROZENLAKE = EnvSpec(
    name="frozenlake",
    summary="FrozenLake-v1 on any map (default the paper's 3x3); slip vector [p, q1, q2] changes",
    set_keys=("p", "slip", "map"),
    params=lake_params,
    model=lake_model,
    world=_lake_world,
    from_dict=lake_from_dict,
    search_config=SearchConfig(c=3.0, share="cell"),
    estimation=EstimationSpec(
        noise_keys={"p": (0.0, 1.0)},
        perturb=lambda true, values: FrozenLakeParams.from_p(values["p"], desc=true.desc) if "p" in values else true,
        estimator=tabular_estimator("LAKE_SLOTS", lake_model),
        drift_estimator=tabular_drift("LAKE_DRIFT", lake_model),
        example_sigma={"p": 0.02},
    ),
    exclusive_sets=(frozenset({"p", "slip"}),),
    fixed_keys=("map",),
    stationary=lambda params: FrozenLakeParams(desc=params.desc),
    example_change={"p": "19/30"},
    stale_q=StaleQSpec(
        encoding="onehot-cell", checkpoint="frozenlake",
        dqn=dict(hidden=(32,), steps=5_000, lr=1e-3, batch_size=32, buffer_size=5_000, learning_starts=200,
                 train_every=1, target_every=100, eps_end=0.05, eps_fraction=0.3, eval_every=1_000,
                 eval_episodes=1)),
    # tabular AlphaZero: no weight decay (with it the 5-layer ReLU net on one-hot inputs collapsed to a constant
    # on some seeds), a small replay buffer (stale targets from early failing episodes biased values down) and
    # 5-step targets bootstrapped with the search value; Cliff also starts half of its episodes from a random cell
    alphazero=AlphaZeroSpec(
        train=dict(iterations=10, episodes_per_iter=8, simulations=25, temperature_moves=3, grad_steps_per_iter=100,
                   weight_decay=0.0, buffer_size=3000, td_steps=5)),
    nsgym=nsgym.LAKE,
)


# -- Cliff Walking -----------------------------------------------------------------------------------


def cliff_params(sets: Mapping[str, str]) -> CliffParams:
    """Cliff params from ``p`` and the grid's ``rows`` and ``cols`` (default the paper's 4x12)."""
    values: dict[str, Any] = {}
    for key, text in sets.items():
        try:
            values[key] = parse_number(text) if key == "p" else int(text.strip())
        except (ValueError, ZeroDivisionError):
            want = "a number" if key == "p" else "an integer"
            raise ParamError(key, f"expected {want}, got {text!r}") from None
    return CliffParams(**values)


def _cliff_world(params: CliffParams) -> Any:
    from agent.worlds.classic import CliffWorld

    return CliffWorld(params)




CLIFFWALKING = EnvSpec(
    name="cliffwalking",
    summary="the paper's stochastic Cliff Walking (default 4x12, any rows x cols): a move other than DOWN "
            "slips down with probability p",
    set_keys=("p", "rows", "cols"),
    params=cliff_params,
    model=cliff_model,
    world=_cliff_world,
    search_config=SearchConfig(c=1.0, share="cell"),
    estimation=EstimationSpec(
        noise_keys={"p": (0.0, 1.0)},
        estimator=tabular_estimator("CLIFF_SLOTS", cliff_model),
        drift_estimator=tabular_drift("CLIFF_DRIFT", cliff_model),
        example_sigma={"p": 0.02},
    ),
    stationary=lambda params: CliffParams(rows=params.rows, cols=params.cols),  # the grid stays, the slip goes
    fixed_keys=("rows", "cols"),
    example_change={"p": "0.2"},
    stale_q=StaleQSpec(
        encoding="onehot-cell", checkpoint="cliffwalking",
        dqn=dict(hidden=(64,), steps=40_000, lr=2e-3, lr_final=1e-4, batch_size=64, buffer_size=40_000,
                 learning_starts=500, train_every=1, target_every=50, eps_end=0.05, eps_fraction=0.3,
                 eval_every=2_500, eval_episodes=1)),
    alphazero=AlphaZeroSpec(
        train=dict(iterations=60, episodes_per_iter=8, simulations=100, temperature_moves=5, grad_steps_per_iter=100,
                   exploring_starts=0.5, weight_decay=0.0, buffer_size=3000, td_steps=5)),
)


# -- NS-Gym's slip-vector grids: gymnasium's Cliff Walking as NS-Gym wraps it, and the Bridge --------------


class SlipGrid:
    """The params, model and drift estimator of a grid whose one parameter is a slip vector over ``n``
    directions (``agent.models.<module>``: ``<Params>`` with ``slip`` and ``from_p``, and ``make_model``): the
    ``--set`` keys ``p`` (the others (1 - p) / (n - 1) each) or ``slip`` (``n`` numbers)."""

    def __init__(self, name: str, module: str, params: str, n: int) -> None:
        self.name, self.module, self.class_name, self.n = name, module, params, n

    def _mod(self) -> Any:
        import importlib

        return importlib.import_module(f"agent.models.{self.module}")

    def _cls(self) -> Any:
        return getattr(self._mod(), self.class_name)

    def params(self, sets: Mapping[str, str]) -> Any:
        cls = self._cls()
        if "p" in sets and "slip" in sets:
            raise ParamError("slip", "give either p or slip, not both")
        try:
            if "slip" in sets:
                return cls(slip=tuple(parse_number(x) for x in sets["slip"].split(",")))
            if "p" in sets:
                return cls.from_p(parse_number(sets["p"]))
        except (ValueError, ZeroDivisionError):
            key = "slip" if "slip" in sets else "p"
            raise ParamError(key, f"expected numbers, got {sets[key]!r}") from None
        return cls()

    def from_dict(self, data: Mapping[str, Any]) -> Any:
        unknown = set(data) - {"slip"}
        if unknown:
            raise ParamError(sorted(unknown)[0], f"unknown field for {self.name}; accepted: slip")
        slip = data.get("slip", [1.0] + [0.0] * (self.n - 1))
        if not isinstance(slip, list | tuple):
            raise ParamError("slip", f"expected a list of {self.n} probabilities")
        return self._cls()(slip=tuple(slip))

    def model(self, params: Any) -> Any:
        return self._mod().make_model(params)

    def drift(self, params: Any, **options: Any) -> Any:
        from agent.estimation.drift import DriftSlots, TabularDrift

        cls, rest = self._cls(), self.n - 1
        slots = DriftSlots(key="p", value=lambda prm: prm.slip[0], split=lambda prm: None,
                           probs=lambda v, r: np.array([v] + [(1.0 - v) / rest] * rest),
                           params=lambda v, r, start: cls.from_p(min(1.0, max(0.0, v))))
        return TabularDrift(params, slots, self.model(params).tables, **options)

    def spec(self, summary: str, adapter: Any) -> EnvSpec:
        """The registered spec: the cell-sharing Bellman search, the drift estimator, NS-Gym's ``adapter``."""
        return EnvSpec(name=self.name, summary=summary, set_keys=("p", "slip"), params=self.params, model=self.model,
                       from_dict=self.from_dict, search_config=SearchConfig(c=1.0, share="cell"),
                       estimation=EstimationSpec(drift_estimator=self.drift),
                       exclusive_sets=(frozenset({"p", "slip"}),), nsgym=adapter)


GYMCLIFF = SlipGrid("gymcliff", "gymcliff", "GymCliffParams", 4).spec(
    "gymnasium's CliffWalking-v1 as NS-Gym wraps it: -1 a step, -100 and back to the start on the cliff; the slip "
    "vector over four directions changes", nsgym.CLIFF)

BRIDGE = SlipGrid("bridge", "bridge", "BridgeParams", 3).spec(
    "NS-Gym's Bridge (ns_gym/Bridge-v0): a narrow bridge between two goals, holes on both sides (-1 and the end); "
    "the slip vector over three directions changes", nsgym.BRIDGE)


# -- LunarLander -------------------------------------------------------------------------------------


def _lunar_params(sets: Mapping[str, str]) -> Any:
    from agent.models.lunarlander import LunarLanderParams

    return number_params(LunarLanderParams, sets)


def _lunar_model(params: Any) -> Any:
    from agent.models.lunarlander import LunarLanderModel

    return LunarLanderModel(params)


def _lunar_world(params: Any) -> Any:
    from agent.worlds.lunarlander import LunarLanderWorld

    return LunarLanderWorld(params)


def _lunar_search(model: Any, config: SearchConfig) -> Any:
    from agent.search.reference import ReferenceSearch

    return ReferenceSearch(model, config, max_outcomes=1)


def _lunar_snapshot(model: Any, world: Any) -> list[float]:
    from agent.models.lunarlander_snapshot import encode

    return encode(world.model_state())


def _lunar_from_snapshot(model: Any, snapshot: Sequence[float], step: int) -> Any:
    from agent.models.lunarlander_snapshot import decode

    return decode(snapshot, step)


def _lunar_encoder(params: Any) -> Any:
    from agent.models.lunarlander import observation  # == LunarLanderModel.state_vector

    return lambda s: observation(s).astype(np.float64)


LUNARLANDER = EnvSpec(
    name="lunarlander",
    summary="LunarLander-v3 (Box2D); wind, turbulence and gravity change",
    set_keys=("wind_power", "turbulence_power", "gravity"),
    params=_lunar_params,
    model=_lunar_model,
    world=_lunar_world,
    # depth 30, as the reproduction runs it: a random rollout to 500 steps of Box2D costs ~3 ms, and a 20 ms
    # decision would get ~6 iterations
    search_config=SearchConfig(c=50.0, max_depth=30),
    search=_lunar_search,
    # Box2D steps from Python: the reproduce grid's α and iterations, 2 episodes a round of 100 steps, so that the
    # daemon's sweep takes ~9 CPU seconds (4 episodes of 200 steps took 4.4 times as long; studies/lunar_sweep.py)
    best=Preset(sweep_grid=(0.0, 0.5, 0.9, 1.0), sweep_iterations=5, sweep_episodes=2, sweep_horizon=100),
    wire=WireCodec(
        encode_observation=lambda model, world: [float(v) for v in np.asarray(world.obs, dtype=np.float64)],
        # the observation does not determine the Box2D state: the agent plans from this snapshot
        encode_snapshot=_lunar_snapshot,
        decode_snapshot=_lunar_from_snapshot,
    ),
    estimation=EstimationSpec(
        noise_keys={"wind_power": (0.0, 20.0), "turbulence_power": (0.0, 2.0), "gravity": (-11.999, -1e-3)},
        example_sigma={"wind_power": 1.0},
    ),
    example_change={"wind_power": "15"},
    stale_q=StaleQSpec(
        encoding="lunarlander-obs8", encoder=_lunar_encoder, obs_dim=lambda params: 8, checkpoint="lunarlander",
        dqn=dict(hidden=(128, 128), steps=1_000_000, lr=5e-4, lr_final=5e-5, batch_size=64, buffer_size=200_000,
                 learning_starts=5_000, train_every=4, gradient_steps=1, target_every=4, tau=0.01, eps_end=0.01,
                 eps_fraction=0.2, eval_every=10_000, eval_episodes=20, reselect_top=8, reselect_episodes=100)),
    alphazero=AlphaZeroSpec(  # a short attempt (the paper's AlphaZero did not converge here)
        encoding="lunarlander-obs8-scaled", encoder=_lunar_encoder, obs_dim=8,
        obs_scale=(1.0, 1.5, 2.0, 2.0, 1.0, 2.0, 1.0, 1.0),  # roughly into [-1, 1]
        fields=("x", "y", "vx", "vy", "angle", "angular_velocity", "leg0_contact", "leg1_contact"),
        source="model state_vector (gymnasium's 8-dim observation)", hidden=(64,) * 5,
        value_scale=100.0,  # discounted returns are O(100) (±100 at termination plus the shaping)
        eval_episodes=5,
        train=dict(iterations=100, episodes_per_iter=4, simulations=32, max_episode_steps=300, temperature_moves=30,
                   grad_steps_per_iter=100, dirichlet_alpha=0.5)),
)

SPECS = (CARTPOLE, FROZENLAKE, CLIFFWALKING, LUNARLANDER, GYMCLIFF, BRIDGE, *control.SPECS, *continuous.SPECS)
