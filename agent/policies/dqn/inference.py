"""The stale Q's DQN: numpy inference on exported weights, and the stale Q source built on it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.models import ParamError
from agent.policies.dqn.encoding import ONEHOT, _spec, encoding, make_encoder, n_cells, obs_dim
from agent.search.mlp import mlp_single

if TYPE_CHECKING:
    import torch

# ---------------------------------------------------------------------------------------------
# Numpy inference


def export_weights(state_dict: dict[str, torch.Tensor | np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(W, b), ...]`` as float64 numpy arrays from an MLP state_dict of tensors or arrays (in order)."""
    t = [np.array(v.detach().cpu().double().numpy() if hasattr(v, "detach") else v, dtype=np.float64)
         for v in state_dict.values()]
    return [(t[i], t[i + 1]) for i in range(0, len(t), 2)]


def pack_weights(weights: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """``(flat, sizes)``: per layer ``W.T`` (row i: the weights out of input i) then ``b``, in one float64 vector."""
    flat = np.concatenate([np.concatenate([w.T.ravel(), b]) for w, b in weights]).astype(np.float64)
    sizes = np.array([weights[0][0].shape[1], *(b.shape[0] for _, b in weights)], dtype=np.int64)
    return flat, sizes


def forward(weights: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """The MLP in numpy: ``x`` of shape (d,) or (n, d) -> Q of shape (n_actions,) or (n, n_actions)."""
    last = len(weights) - 1
    for i, (w, b) in enumerate(weights):
        x = x @ w.T + b
        if i < last:
            np.maximum(x, 0.0, out=x)
    return x


def npz_layers(data: Any, name: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The layers ``name_0_w``, ``name_0_b``, ``name_1_w``, … of an opened ``.npz``, as float64 ``(W, b)`` pairs."""
    out, i = [], 0
    while f"{name}_{i}_w" in data:
        out.append((np.asarray(data[f"{name}_{i}_w"], np.float64), np.asarray(data[f"{name}_{i}_b"], np.float64)))
        i += 1
    return out


def save_npz(path: str | Path, arrays: dict[str, Any], layers: dict[str, list[tuple[np.ndarray, np.ndarray]]]
             ) -> Path:
    """Write ``arrays`` and each named list of ``(W, b)`` layers (as :func:`npz_layers` reads them back) to
    ``path`` (``.npz``, numbers only; its folder made where missing)."""
    arrays = dict(arrays)
    for name, named in layers.items():
        for i, (w, b) in enumerate(named):
            arrays[f"{name}_{i}_w"], arrays[f"{name}_{i}_b"] = w, b
    path = Path(path).with_suffix(".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)
    return path


def torch_linears(module: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``(W, b)`` of every ``torch.nn.Linear`` in ``module``, in order, as float64 arrays (an export)."""
    import torch

    return [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
            for m in module.modules() if isinstance(m, torch.nn.Linear)]


class StaleQ:
    """The stale Q source: ``q(state) -> np.ndarray`` of Q per action, computed without torch.

    ``state`` is a model state (what the planner passes). For one-hot encodings the network is a
    function of the cell only, so the Q of every cell is computed once (numpy) and a call is a
    table lookup; otherwise the exported float64 weights go through :func:`mlp_single` (numba,
    compiled and cached on disk, warmed up here).
    """

    def __init__(self, state_dict: dict[str, torch.Tensor | np.ndarray], meta: dict[str, Any]) -> None:
        env = meta["env"]
        self.env = env
        self.meta = meta
        params = _params_from_meta(env, meta.get("params"))
        self.encoding = meta["encoding"]
        if self.encoding != encoding(env):
            raise ParamError("encoding", f"{self.encoding!r} is not {env}'s encoding {encoding(env)!r}")
        self.weights = export_weights(state_dict)
        self.n_actions = int(self.weights[-1][1].shape[0])
        self.input_dim = int(self.weights[0][0].shape[1])
        self.table: np.ndarray | None = None
        self.packed: tuple[np.ndarray, np.ndarray] | None = None  # (flat, sizes) for a compiled search's leaves
        if self.encoding == "onehot-cell":
            self.table = forward(self.weights, np.eye(n_cells(env, params)))
            self.table.flags.writeable = False
            self._call = self._lookup
        else:
            self._flat, self._sizes = pack_weights(self.weights)
            self._encode = make_encoder(env, params)
            self._call = self._generic
            self.packed = (self._flat, self._sizes)
            mlp_single(np.zeros(self._sizes[0]), self._flat, self._sizes)  # compile / load from cache now

    @classmethod
    def load(cls, env: str, path: Path | str | None = None) -> StaleQ:
        """Load ``path`` (default: the shipped checkpoint of ``env``); raises ``CheckpointError``."""
        from agent.policies.checkpoints import default_checkpoint, load_weights

        sd, meta = load_weights(path if path is not None else default_checkpoint(env), env=env, kind="dqn")
        return cls(sd, meta)

    def __call__(self, state: Any) -> np.ndarray:
        return self._call(state)

    def at_step(self, t: int) -> np.ndarray | None:
        """``Q[cell, action]`` of every cell at step ``t`` where the network sees the cell alone (one-hot
        encodings), else None."""
        return self.table

    def _lookup(self, state: Any) -> np.ndarray:
        return self.table[state.cell]

    def _generic(self, state: Any) -> np.ndarray:
        return mlp_single(self._encode(state), self._flat, self._sizes)

    def values(self, x: np.ndarray) -> np.ndarray:
        """Q of already-encoded inputs, shape (d,) or (n, d)."""
        return forward(self.weights, np.asarray(x, dtype=np.float64))

    def misfit(self, model: Any) -> str | None:
        """Why this network cannot serve ``model`` (input size or action count), or None if it can."""
        want = obs_dim(self.env, model.params)
        if self.input_dim != want:
            what = f"a {want}-cell map" if self.encoding == ONEHOT else f"{want} inputs"
            layers = self.meta["layers"]
            return f"the network takes {self.input_dim} inputs, the model needs {want} ({what}; layers {layers})"
        if self.n_actions != model.n_actions:
            return f"the network has {self.n_actions} actions, the model has {model.n_actions}"
        return None


def _params_from_meta(env: str, params: dict | None) -> Any:
    """The params value recorded in a sidecar (it sets the one-hot length of a tabular network)."""
    spec = _spec(env)
    if not params:
        return spec.default_params()
    try:
        return spec.params_from_dict(params)
    except ParamError as e:
        raise ParamError("params", f"the sidecar's params are not valid {env} params ({e})") from None


def load_stale_q(env: str, path: Path | str | None = None) -> StaleQ:
    """The stale Q of ``env`` from ``path`` or the shipped checkpoint."""
    return StaleQ.load(env, path)
