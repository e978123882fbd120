"""pamcts: Policy-Augmented MCTS, an online agent that keeps acting well when its environment changes.

The public API. At decision time PA-MCTS picks ``argmax_a α·Q_stale(s,a) + (1-α)·Ḡ(s,a)``: ``Q_stale``
was learned before the change, ``Ḡ`` are the root returns of a search on an up-to-date model::

    import agent

    params = agent.make_params("frozenlake", {"map": "4x4", "p": "0.8"})
    planner = agent.make_planner("frozenlake", params, alpha=0.5)
    decision = planner.decide(planner.model.initial(None), 0, agent.Budget(iterations=100), seed=0)
    sweep = agent.select_alpha(planner.search, planner.q_fn, score="tables")

Environments are registered :class:`EnvSpec` values (:mod:`agent.envs`); :func:`register` adds one.
Importing this package loads neither Zenoh, pydantic nor matplotlib: the nodes and the experiments
live in their own modules.
"""

from agent.alpha import SweepConfig, SweepResult, select_alpha
from agent.envs import (
    EnvSpec,
    StaleQSpec,
    check_spec,
    default_params,
    make_model,
    make_params,
    make_search,
    make_world,
    register,
)
from agent.envs import get as get_env
from agent.envs import names as env_names
from agent.errors import CheckpointError, SpecCheckError
from agent.models.base import GAMMA, Model, ParamError, TabularModelProtocol
from agent.pamcts import Decision, Planner, choose, mix
from agent.planner import make_planner
from agent.policies.stale import optimal_q, stale_q
from agent.search.types import Budget, Search, SearchConfig, SearchResult

__version__ = "0.1.0"

#: The names of 0.1.0, kept as aliases for one release: ``get`` is :func:`get_env`, ``names`` is :func:`env_names`.
get = get_env
names = env_names

__all__ = [
    "GAMMA",
    "Budget",
    "CheckpointError",
    "Decision",
    "EnvSpec",
    "Model",
    "ParamError",
    "Planner",
    "Search",
    "SearchConfig",
    "SearchResult",
    "SpecCheckError",
    "StaleQSpec",
    "SweepConfig",
    "SweepResult",
    "TabularModelProtocol",
    "__version__",
    "check_spec",
    "choose",
    "default_params",
    "env_names",
    "get",
    "get_env",
    "make_model",
    "make_params",
    "make_planner",
    "make_search",
    "make_world",
    "mix",
    "names",
    "optimal_q",
    "register",
    "select_alpha",
    "stale_q",
]
