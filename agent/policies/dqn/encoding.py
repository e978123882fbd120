"""The stale Q's DQN: how a model state becomes the network's input."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from agent.models import ParamError

#: The encoding of tabular models: a one-hot of the cell.
ONEHOT = "onehot-cell"

# ---------------------------------------------------------------------------------------------
# Observation encoding (model state -> network input)



def _spec(env: str) -> Any:
    from agent.envs import get

    return get(env)


def encoding(env: str) -> str:
    """The network input of ``env`` as named in checkpoint sidecars (see the module docstring)."""
    return _spec(env).stale_q.encoding


def n_cells(env: str, params: Any = None) -> int:
    """Number of cells of a tabular environment (FrozenLake's depends on the map)."""
    tables = getattr(_spec(env).make_model(params), "tables", None)
    if tables is None:
        raise ParamError("env", f"{env!r} is not tabular")
    return tables.n_cells


def n_actions(env: str, params: Any = None) -> int:
    return int(_spec(env).make_model(params).n_actions)


def obs_dim(env: str, params: Any = None) -> int:
    """Length of :func:`encode`'s vector."""
    stale = _spec(env).stale_q
    if stale.encoding == ONEHOT:
        return n_cells(env, params)
    if stale.obs_dim is None:
        raise ParamError("env", f"{env}: the spec's stale_q gives no obs_dim for encoding {stale.encoding!r}")
    return int(stale.obs_dim(params if params is not None else _spec(env).default_params()))


def make_encoder(env: str, params: Any = None) -> Callable[[Any], np.ndarray]:
    """``state -> float64 vector`` for ``env`` (``params``: FrozenLake's map sets the one-hot length)."""
    spec = _spec(env)
    if spec.stale_q.encoding == ONEHOT:
        eye = np.eye(n_cells(env, params))
        return lambda s: eye[s.cell]
    params = params if params is not None else spec.default_params()
    if spec.stale_q.encoder is not None:
        return spec.stale_q.encoder(params)
    model = spec.make_model(params)
    return lambda s: np.asarray(model.state_vector(s), dtype=np.float64)


def encode(env: str, state: Any, params: Any = None) -> np.ndarray:
    """The network input of a model ``state`` (see the module docstring for each encoding)."""
    return make_encoder(env, params)(state)
