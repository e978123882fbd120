"""NS-Gym's own environments as the simulator's world: parameters moved by NS-Gym's schedulers.

A :class:`Scenario` builds one NS-Gym env the way the competition's examples do (or a drift variant of
one) at a notification level; :data:`SCENARIOS` names them. :class:`NSGymWorld` runs such an env behind
the simulator's world interface (``reset``, ``step``, ``model_state``, ``t``, ``params``, ``obs``) and
reads its true parameters after every step through the environment's
:class:`~agent.envs.nsgym.NSGymSpec`, so the simulator can publish each value the schedulers move to.
``ns_gym`` is imported only when an env is built (the ``nsgym`` extra).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from agent.models.base import ParamError

LEVELS = ("full", "flag", "none")
LAKE_MAP = ("SFFF", "FHFH", "FFFH", "HFFG")  # FrozenLake-v1's own 4x4 map


@dataclass(frozen=True)
class Scenario:
    """One NS-Gym env: our spec ``env``, the gymnasium id NS-Gym wraps and how the env is built.

    ``build(level)`` returns the NS-Gym env at notification ``level`` (:data:`LEVELS`); ``sets`` are the
    ``--set`` values of its initial parameters (what the detector and the agent start from).
    """

    name: str
    env: str
    env_id: str
    summary: str
    build: Callable[[str], Any]
    sets: Mapping[str, str] = field(default_factory=dict)


def notify(level: str) -> dict[str, bool]:
    """NS-Gym's two notification flags for ``level``; ParamError naming ``level`` for another."""
    if level not in LEVELS:
        raise ParamError("level", f"{level!r}; accepted: {', '.join(LEVELS)}")
    return {"change_notification": level != "none", "delta_change_notification": level == "full"}


def _ns_gym() -> None:
    try:
        import ns_gym  # noqa: F401
    except ImportError:
        raise ParamError("nsgym", "NS-Gym worlds need the ns-gym package: pip install 'pamcts[nsgym]'") from None


def lake_env(k: float) -> Callable[[str], Any]:
    """FrozenLake-v1 4x4, intended-move probability -k every step from [1, 0, 0]."""

    def build(level: str) -> Any:
        _ns_gym()
        import gymnasium as gym
        from ns_gym.schedulers import ContinuousScheduler
        from ns_gym.update_functions import DistributionDecrementUpdate
        from ns_gym.wrappers import NSFrozenLakeWrapper

        fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
        return NSFrozenLakeWrapper(gym.make("FrozenLake-v1", is_slippery=False), {"P": fn},
                                   initial_prob_dist=[1, 0, 0], **notify(level))

    return build


def cart_env(masspole_k: float) -> Callable[[str], Any]:
    """CartPole-v1, masspole +k every step, gravity a random walk (σ = 1) every 3 steps."""

    def build(level: str) -> Any:
        _ns_gym()
        import gymnasium as gym
        from ns_gym.schedulers import ContinuousScheduler, PeriodicScheduler
        from ns_gym.update_functions import IncrementUpdate, RandomWalk
        from ns_gym.wrappers import NSClassicControlWrapper

        params = {"masspole": IncrementUpdate(ContinuousScheduler(), k=masspole_k),
                  "gravity": RandomWalk(PeriodicScheduler(period=3))}
        return NSClassicControlWrapper(gym.make("CartPole-v1"), params, **notify(level))

    return build


def cliff_env(k: float) -> Callable[[str], Any]:
    """CliffWalking-v1 (200-step limit), intended-move probability -k every step from [1, 0, 0, 0]."""

    def build(level: str) -> Any:
        _ns_gym()
        import gymnasium as gym
        from ns_gym.schedulers import ContinuousScheduler
        from ns_gym.update_functions import DistributionDecrementUpdate
        from ns_gym.wrappers import NSCliffWalkingWrapper

        fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
        return NSCliffWalkingWrapper(gym.make("CliffWalking-v1", max_episode_steps=200), {"P": fn},
                                     initial_prob_dist=[1, 0, 0, 0], **notify(level))

    return build


def bridge_env(k: float) -> Callable[[str], Any]:
    """NS-Gym's Bridge (100-step limit), intended-move probability -k every step from [1, 0, 0]."""

    def build(level: str) -> Any:
        _ns_gym()
        import gymnasium as gym
        from ns_gym.schedulers import ContinuousScheduler
        from ns_gym.update_functions import DistributionDecrementUpdate
        from ns_gym.wrappers import NSBridgeWrapper

        fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
        return NSBridgeWrapper(gym.make("ns_gym/Bridge-v0"), {"P": fn}, initial_prob_dist=[1, 0, 0], **notify(level))

    return build


def control_env(env_id: str, increments: Mapping[str, float]) -> Callable[[str], Any]:
    """A classic-control env (``env_id``) whose attributes move by ``increments[attr]`` every step."""

    def build(level: str) -> Any:
        _ns_gym()
        import gymnasium as gym
        from ns_gym.schedulers import ContinuousScheduler
        from ns_gym.update_functions import IncrementUpdate
        from ns_gym.wrappers import NSClassicControlWrapper

        params = {a: IncrementUpdate(ContinuousScheduler(), k=k) for a, k in increments.items()}
        return NSClassicControlWrapper(gym.make(env_id), params, **notify(level))

    return build


_LAKE_SETS = {"map": "/".join(LAKE_MAP), "p": "1"}
SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("lake", "frozenlake", "FrozenLake-v1", "FrozenLake 4x4, p -0.025 every step", lake_env(0.025),
             _LAKE_SETS),
    Scenario("lake-slow", "frozenlake", "FrozenLake-v1", "FrozenLake 4x4, p -0.01 every step", lake_env(0.01),
             _LAKE_SETS),
    Scenario("lake-fast", "frozenlake", "FrozenLake-v1", "FrozenLake 4x4, p -0.05 every step", lake_env(0.05),
             _LAKE_SETS),
    Scenario("cart", "cartpole", "CartPole-v1", "CartPole, masspole +0.1 every step, gravity random walk every 3",
             cart_env(0.1)),
    Scenario("cart-fast", "cartpole", "CartPole-v1",
             "CartPole, masspole +0.3 every step, gravity random walk every 3", cart_env(0.3)),
    Scenario("cliff", "gymcliff", "CliffWalking-v1", "CliffWalking-v1 (200 steps), p -0.01 every step",
             cliff_env(0.01), {"p": "1"}),
    Scenario("bridge", "bridge", "ns_gym/Bridge-v0", "Bridge (100 steps), p -0.1 every step", bridge_env(0.1),
             {"p": "1"}),
    Scenario("acrobot", "acrobot", "Acrobot-v1", "Acrobot-v1, both link masses +0.004 every step (x3 at step 500)",
             control_env("Acrobot-v1", {"LINK_MASS_1": 0.004, "LINK_MASS_2": 0.004})),
    Scenario("mountaincar", "mountaincar", "MountainCar-v0", "MountainCar-v0, force +5e-6 every step (x2 at step 200)",
             control_env("MountainCar-v0", {"force": 5e-6})),
)}


def scenario(name: str) -> Scenario:
    """The scenario named ``name``; ParamError naming ``nsgym`` and the accepted names otherwise."""
    if name not in SCENARIOS:
        raise ParamError("nsgym", f"{name!r}; accepted: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


class NSGymWorld:
    """An NS-Gym env behind the simulator's world interface; ``params`` follow its schedulers.

    ``reset(seed)`` and ``step(action)`` run the env (NS-Gym moves the parameters at the start of a
    step, before the move); afterwards ``params`` are those that governed the last move (after a reset,
    the initial ones), read by the spec's NS-Gym adapter. ``set_params`` is refused: NS-Gym's update
    functions own the parameters.
    """

    def __init__(self, spec: Any, sc: Scenario, level: str = "full") -> None:
        if spec.nsgym is None:
            raise ParamError("nsgym", f"{spec.name} has no NS-Gym adapter (its spec's nsgym field)")
        self.spec, self.scenario, self.adapter = spec, sc, spec.nsgym
        self.env = sc.build(level)
        self.t = 0
        self.obs: Any = None  # the env's state (an NS-Gym observation's "state")
        self.reset(0)
        self.step(0)  # NS-Gym's first step imports and compiles (~0.8 s on FrozenLake): not inside a tick
        self.reset(0)

    def read_params(self) -> Any:
        """The env's parameters now, as the spec's params."""
        return self.spec.params_from_dict(self.adapter.read(self.env))

    def reset(self, seed: int) -> Any:
        obs, _ = self.env.reset(seed=int(seed))
        self.obs = obs["state"] if isinstance(obs, Mapping) else obs
        self.t = 0
        self.params = self.read_params()
        return self.obs

    def step(self, action: int) -> tuple[Any, float, bool, bool]:
        obs, reward, term, trunc, _ = self.env.step(int(action))
        self.obs = obs["state"] if isinstance(obs, Mapping) else obs
        self.t += 1
        self.params = self.read_params()
        return self.obs, float(getattr(reward, "reward", reward)), bool(term), bool(trunc)

    def set_params(self, params: Any) -> None:
        if params != self.params:
            raise ParamError("set", f"the NS-Gym world {self.scenario.name!r} moves its parameters by its own "
                                    "schedulers; changes cannot be injected")

    def model_state(self) -> Any:
        return self.adapter.state(self.env, self.obs)


__all__ = ["LAKE_MAP", "LEVELS", "SCENARIOS", "NSGymWorld", "Scenario", "notify", "scenario"]
