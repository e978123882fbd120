"""Environments defined outside the package, the way a user writes them (see docs/extending.md).

* ``chain``: a tabular corridor with a slip parameter ``p``, as a functional model with transition
  tables (so it gets the compiled UCT, the Bellman search and the exact α sweep) and a tiny
  gymnasium env of its own as the world.
* ``gymcartpole``: gymnasium's own ``CartPole-v1`` planned by copying it (:mod:`agent.models.gym_copy`).
  It also meets NS-Gym: ``NSChainWrapper`` (:func:`ns_chain`) is an NS-Gym ``NSWrapper`` of the user's own
  that drifts ``p``, and the spec's ``nsgym`` adapter lets ``agent.nsgym.get_agent("UserChain-v0")`` play it.
* ``walk``: a 1-d walk to a goal as a compiled model (``step`` an ``@njit`` function over a params array,
  :mod:`agent.envs.compiled`), played in the model itself.

Importing this module registers them, as a user's module would; the module is named in
``PAMCTS_ENV_MODULES`` by :func:`agent.envs.register`, so spawned processes (evaluation workers, the
daemon's α sweep) import it and find the environments too.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from agent.envs import EnvSpec, EstimationSpec, StaleQSpec, number_params, register
from agent.envs.compiled import compiled_spec
from agent.envs.gym_copy import gym_spec
from agent.envs.nsgym import NSGymSpec, cell_state
from agent.models.base import check_real
from agent.models.compiled import Dynamics
from agent.models.tabular import Tables, TabularModel, TabularState, new_tables
from agent.search.types import SearchConfig

# -- chain: cells 0..5; 0 is a pit (ends, 0), 5 the goal (ends, +1); start in cell 1 -------------------

N_CELLS, START, PIT, GOAL = 6, 1, 0, 5
MAX_STEPS = 30
LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class ChainParams:
    """``p``: the probability that a move goes the other way."""

    p: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", check_real("p", self.p, 0.0, 1.0))

    def to_dict(self) -> dict:
        return {"p": self.p}


def move(cell: int, action: int) -> int:
    return cell - 1 if action == LEFT else cell + 1


def chain_tables(params: ChainParams) -> Tables:
    """Outcome slots: [the intended move, the slipped (opposite) move]."""
    t = new_tables(N_CELLS, 2, 2, START)
    for s in range(N_CELLS):
        for a in (LEFT, RIGHT):
            if s in (PIT, GOAL):  # absorbing
                t.probs[s, a] = (1.0, 0.0)
                t.nxt[s, a] = s
                t.done[s, a] = True
                continue
            for k, (prob, b) in enumerate(((1.0 - params.p, a), (params.p, 1 - a))):
                n = move(s, b)
                t.probs[s, a, k] = prob
                t.nxt[s, a, k] = n
                t.rbase[s, a, k] = 1.0 if n == GOAL else 0.0
                t.done[s, a, k] = n in (PIT, GOAL)
    return t


def chain_model(params: ChainParams) -> TabularModel:
    return TabularModel("chain", params, chain_tables(params), MAX_STEPS)


class ChainEnv(gym.Env):
    """The chain as a gymnasium env (its own sampling, not the tables), with ``set_params``."""

    def __init__(self, p: float = 0.0) -> None:
        self.params = ChainParams(p)
        self.observation_space = spaces.Discrete(N_CELLS)
        self.action_space = spaces.Discrete(2)
        self.s = START

    def set_params(self, params: ChainParams) -> None:
        self.params = params

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.s = START
        return self.s, {}

    def step(self, action: int):
        slipped = self.np_random.random() < self.params.p
        self.s = move(self.s, 1 - int(action) if slipped else int(action))
        return self.s, float(self.s == GOAL), self.s in (PIT, GOAL), False, {}


class ChainWorld:
    """The world: ``reset(seed)``, ``step``, ``set_params``, ``model_state``, ``t`` (truncates at 30)."""

    def __init__(self, params: ChainParams) -> None:
        self.env = ChainEnv(params.p)
        self.params = params
        self.t = 0

    def reset(self, seed: int) -> int:
        self.t = 0
        return self.env.reset(seed=int(seed))[0]

    def step(self, action: int) -> tuple[int, float, bool, bool]:
        obs, r, term, _, _ = self.env.step(action)
        self.t += 1
        return obs, r, term, self.t >= MAX_STEPS

    def set_params(self, params: ChainParams) -> None:
        self.env.set_params(params)
        self.params = params

    def model_state(self) -> TabularState:
        return TabularState(self.env.s, self.t)


def chain_drift(params: ChainParams, **options):
    """The drift estimator of ``p`` from the agent's own transitions (slots [1 - p, p])."""
    from agent.estimation.drift import DriftSlots, TabularDrift

    slots = DriftSlots(key="p", value=lambda prm: prm.p, split=lambda prm: None,
                       probs=lambda v, r: np.array([1.0 - v, v]),
                       params=lambda v, r, start: ChainParams(min(1.0, max(0.0, v))))
    return TabularDrift(params, slots, chain_tables(params), **options)


def chain_ahead(params: ChainParams, trend: dict, steps: float) -> ChainParams:
    return ChainParams(min(1.0, max(0.0, params.p + float(trend.get("p", 0.0)) * steps)))


#: How NS-Gym's ``UserChain-v0`` (a ``ChainEnv`` in ``NSChainWrapper``) meets the chain spec.
CHAIN_NSGYM = NSGymSpec(ids=("UserChain-v0",), read=lambda env: {"p": float(env.unwrapped.params.p)}, state=cell_state,
                        ahead=chain_ahead, scalars=lambda prm: {"p": prm.p}, max_steps=MAX_STEPS)

CHAIN = EnvSpec(
    name="chain",
    summary="a 6-cell corridor: pit left, goal right; a move goes the other way with probability p",
    set_keys=("p",),
    params=lambda sets: number_params(ChainParams, sets),
    model=chain_model,
    world=ChainWorld,
    search_config=SearchConfig(c=1.0, share="cell"),
    estimation=EstimationSpec(noise_keys={"p": (0.0, 1.0)}, drift_estimator=chain_drift),
    stale_q=StaleQSpec(encoding="onehot-cell"),  # no shipped checkpoint: the stale Q is value iteration
    nsgym=CHAIN_NSGYM,
)


def ns_chain(update, change_notification: bool = False, delta_change_notification: bool = False):
    """``ChainEnv`` (30-step limit) in an NS-Gym wrapper of the user's own whose ``p`` moves by ``update`` (an
    NS-Gym update function) at every step: NS-Gym's way for an env it does not know (``base.NSWrapper``, the
    env's class in ``base.TUNABLE_PARAMS``)."""
    import copy

    from ns_gym import base

    base.TUNABLE_PARAMS.setdefault("ChainEnv", {"p": 0.0})

    class NSChainWrapper(base.NSWrapper):
        def __init__(self, env, tunable_params, **flags):
            super().__init__(env, tunable_params, **flags)
            self.initial_p = env.unwrapped.params.p

        def step(self, action):
            fn = self.tunable_params["p"]
            p, fired, delta = fn(self.unwrapped.params.p, self.t)
            if not (self.is_sim_env and not self.in_sim_change):
                self.unwrapped.set_params(ChainParams(min(1.0, max(0.0, p))))
            obs, r, term, trunc, info = super().step(action, env_change={"p": fired}, delta_change={"p": delta})
            return obs, r, term, trunc or self.t >= MAX_STEPS, info

        def reset(self, *, seed=None, options=None):
            self.unwrapped.set_params(ChainParams(self.initial_p))
            return super().reset(seed=seed, options=options)

        def __deepcopy__(self, memo):
            sim = NSChainWrapper(ChainEnv(self.unwrapped.params.p), copy.deepcopy(self.tunable_params, memo),
                                 change_notification=self.change_notification,
                                 delta_change_notification=self.delta_change_notification)
            sim.initial_p, sim.t, sim.has_reset, sim.unwrapped.s = self.initial_p, self.t, True, self.unwrapped.s
            return sim

        def get_planning_env(self):
            sim = copy.deepcopy(self)
            sim.is_sim_env = True
            if not self.delta_change_notification:  # as NS-Gym's own wrappers: the initial params
                sim.unwrapped.set_params(ChainParams(self.initial_p))
            return sim

    return NSChainWrapper(ChainEnv(0.0), {"p": update}, change_notification=change_notification,
                          delta_change_notification=delta_change_notification)


# -- gymcartpole: gymnasium's CartPole-v1, copied ------------------------------------------------------


@dataclass(frozen=True)
class PoleParams:
    gravity: float = 9.8
    masspole: float = 0.1

    def to_dict(self) -> dict:
        return {"gravity": self.gravity, "masspole": self.masspole}


def set_pole(env: gym.Env, params: PoleParams) -> None:
    env.gravity, env.masspole = params.gravity, params.masspole
    env.total_mass = env.masspole + env.masscart  # CartPoleEnv derives these once, in __init__
    env.polemass_length = env.masspole * env.length


def put_pole(env: gym.Env, obs: np.ndarray) -> None:
    env.state = np.array(obs, dtype=np.float64)


GYM_CARTPOLE = gym_spec("gymcartpole", "CartPole-v1", PoleParams, set_params=set_pole, put_observation=put_pole,
                        search_config=SearchConfig(c=50.0), summary="gymnasium CartPole-v1 through GymCopyModel")

@dataclass(frozen=True)
class WalkParams:
    stride: float = 1.0

    def to_dict(self) -> dict:
        return {"stride": self.stride}

    def as_array(self) -> np.ndarray:
        return np.array([self.stride])


@njit(cache=True)
def walk_step(fp, s, a, out):
    """Action 1 moves right by the stride, 0 left; +1 and the end at position >= 3."""
    out[0] = s[0] + (fp[0] if a == 1 else -fp[0])
    done = out[0] >= 3.0
    return (1.0 if done else 0.0), done


WALK = compiled_spec("walk", Dynamics(name="walk", step=walk_step, initial=lambda fp, rng: np.zeros(1), dim=1,
                                      n_actions=2, max_steps=20),
                     WalkParams, search_config=SearchConfig(c=0.5, max_depth=10), summary="a compiled 1-d walk")

SPECS = (CHAIN, GYM_CARTPOLE, WALK)
for _spec in SPECS:
    register(_spec, replace=True)
