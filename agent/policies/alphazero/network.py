"""AlphaZero baseline: the network, its encoding of model states, and numpy inference (the per-environment settings)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from agent.envs import default_params, get, names, specs
from agent.envs.spec import AlphaZeroSpec
from agent.models.base import ParamError

#: ``kind`` of the sidecar; the shipped files are ``agent/checkpoints/az_<env>.pt`` + ``.json``.
KIND = "alphazero"

#: The encoding of tabular models: a one-hot of the cell (any other encoding is an environment's encoder).
ONEHOT_ENCODING = "onehot-cell"


def available_envs() -> tuple[str, ...]:
    """The registered environments that have AlphaZero settings (``EnvSpec.alphazero``)."""
    return tuple(s.name for s in specs() if s.alphazero is not None)


def _registered(env: str) -> AlphaZeroSpec | None:
    return get(env).alphazero if env in names() else None


def alphazero_spec(env: str) -> AlphaZeroSpec:
    """The AlphaZero settings of ``env``; :class:`ParamError` naming the environments that have them."""
    spec = _registered(env)
    if spec is None:
        raise ParamError("env", f"AlphaZero is not available for {env!r}; accepted: {', '.join(available_envs())}")
    return spec


# ---------------------------------------------------------------------------------------------------------
# Network and encoding
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NetSpec:
    """Everything needed to rebuild a network and feed it: shape, encoding, value scale."""

    env: str
    obs_dim: int
    n_actions: int
    hidden: tuple[int, ...]
    encoding: str  # ONEHOT_ENCODING or the environment's (AlphaZeroSpec.encoding)
    value_scale: float
    obs_scale: tuple[float, ...] = ()


def default_spec(env: str, model: Any, hidden: tuple[int, ...] | None = None) -> NetSpec:
    """The network of ``env`` for ``model``: ``hidden`` (default: the spec's) and the spec's input and scales."""
    az = alphazero_spec(env)
    if az.obs_dim is not None:
        obs_dim = az.obs_dim
    elif getattr(model, "tables", None) is not None:
        obs_dim = model.tables.n_cells
    else:
        raise ParamError("env", f"{env}: a one-hot AlphaZero input needs a tabular model (or give obs_dim)")
    return NetSpec(env, obs_dim, model.n_actions, hidden or az.hidden, az.encoding, az.value_scale, tuple(az.obs_scale))


def _input(spec: NetSpec) -> Callable[[Any], Any]:
    """The environment's state -> vector map behind a network's (non one-hot) encoding."""
    az = alphazero_spec(spec.env)
    if az.encoder is None or az.encoding != spec.encoding:
        raise ParamError(
            "encoding", f"{spec.env} encodes AlphaZero inputs as {az.encoding!r}, the network expects {spec.encoding!r}"
        )
    return az.encoder(default_params(spec.env))  # the network is trained on the stationary params


def encode(spec: NetSpec, state: Any) -> np.ndarray:
    """The network input of a model state (float32)."""
    if spec.encoding == ONEHOT_ENCODING:
        x = np.zeros(spec.obs_dim, np.float32)
        x[int(state.cell)] = 1.0
        return x
    raw = np.asarray(_input(spec)(state), dtype=np.float64)
    return raw.astype(np.float32) / np.asarray(spec.obs_scale, np.float32)


class PolicyValueNet(nn.Module):
    """MLP trunk (ReLU) and one linear head: ``n_actions`` policy logits, then the (scaled) value.

    One head with ``n_actions + 1`` outputs is the same as separate policy and value heads on the trunk,
    and keeps the state_dict a plain chain of (weight, bias) pairs (``layers`` in the sidecar).
    """

    def __init__(self, spec: NetSpec) -> None:
        super().__init__()
        self.spec = spec
        layers: list[nn.Module] = []
        width = spec.obs_dim
        for h in spec.hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(width, spec.n_actions + 1)
        with torch.no_grad():  # start near a uniform policy and a zero value
            self.head.weight.mul_(0.01)
            self.head.bias.zero_()

    @property
    def layers(self) -> list[int]:
        return [self.spec.obs_dim, *self.spec.hidden, self.spec.n_actions + 1]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.head(self.trunk(x))
        return out[..., :-1], out[..., -1]


class NumpyEvaluator:
    """Cheap single-state inference on weights exported from a :class:`PolicyValueNet`.

    ``evaluate(state) -> (priors as a list, value in return units)``. Tabular nets are tabulated for
    every cell once; other results are cached per state (bounded).
    """

    CACHE_MAX = 50_000

    def __init__(self, net: PolicyValueNet) -> None:
        self.spec = net.spec
        sd = {k: v.detach().cpu().double().numpy() for k, v in net.state_dict().items()}
        lin = [m for m in net.trunk if isinstance(m, nn.Linear)]
        self.layers = []
        for i in range(len(lin)):
            self.layers.append((sd[f"trunk.{2 * i}.weight"].copy(), sd[f"trunk.{2 * i}.bias"].copy()))
        hw, hb = sd["head.weight"], sd["head.bias"]
        self.wp, self.bp = hw[:-1].copy(), hb[:-1].copy()
        self.wv, self.bv = hw[-1].copy(), float(hb[-1])
        self.scale = float(self.spec.value_scale)
        self.evals = 0
        self._table: tuple[list, list] | None = None
        self._cache: dict[Any, tuple[list, float]] = {}
        if self.spec.encoding == ONEHOT_ENCODING:
            x = np.eye(self.spec.obs_dim)
            pri, val = self._forward_batch(x)
            self._table = (pri.tolist(), val.tolist())
        else:
            self._inv = 1.0 / np.asarray(self.spec.obs_scale, np.float64)
            self._obs = _input(self.spec)

    def _forward_batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = x
        for w, b in self.layers:
            h = np.maximum(h @ w.T + b, 0.0)
        logits = h @ self.wp.T + self.bp
        logits -= logits.max(axis=-1, keepdims=True)
        p = np.exp(logits)
        p /= p.sum(axis=-1, keepdims=True)
        return p, (h @ self.wv + self.bv) * self.scale

    def evaluate(self, state: Any) -> tuple[list, float]:
        self.evals += 1
        if self._table is not None:
            c = state.cell
            return self._table[0][c], self._table[1][c]
        hit = self._cache.get(state)
        if hit is not None:
            return hit
        h = np.asarray(self._obs(state), dtype=np.float64) * self._inv
        for w, b in self.layers:
            h = w @ h
            h += b
            np.maximum(h, 0.0, out=h)
        logits = self.wp @ h + self.bp
        logits -= logits.max()
        p = np.exp(logits)
        p /= p.sum()
        out = (p.tolist(), float(self.wv @ h + self.bv) * self.scale)
        if len(self._cache) >= self.CACHE_MAX:
            self._cache.clear()
        self._cache[state] = out
        return out
