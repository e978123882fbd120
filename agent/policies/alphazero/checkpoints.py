"""AlphaZero baseline: checkpoints (``.pt`` + JSON sidecar) and planners built from them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agent.envs import default_params
from agent.models.base import GAMMA, ParamError
from agent.policies import checkpoints as ckpt
from agent.policies.alphazero.network import KIND, ONEHOT_ENCODING, NetSpec, PolicyValueNet, _input, alphazero_spec
from agent.policies.alphazero.search import AlphaZeroConfig, AlphaZeroPlanner, AlphaZeroSearch
from agent.policies.checkpoints import CheckpointError


def default_checkpoint(env: str) -> Path:
    """The shipped checkpoint of ``env``: ``agent/checkpoints/az_<env>`` (``.pt`` + ``.json``)."""
    return ckpt.default_checkpoint(env, "az")


def sidecar_fields(net: PolicyValueNet, params: Any) -> dict:
    """The sidecar fields that describe the network (the rest — steps, seed, wall time, eval — is added)."""
    spec = net.spec
    return {
        "kind": KIND,
        "algorithm": "alphazero",
        "env": spec.env,
        "params": params.to_dict(),
        "gamma": GAMMA,
        "layers": net.layers,
        "activation": "relu",
        "heads": {"policy_logits": list(range(spec.n_actions)), "value": spec.n_actions},
        "n_actions": spec.n_actions,
        "value_scale": spec.value_scale,
        "value_target": f"discounted return (gamma={GAMMA}) / value_scale",
        "encoding": spec.encoding,
        "obs_scale": list(spec.obs_scale),
        "observation": _encoding_doc(spec),
    }


def _encoding_doc(spec: NetSpec) -> dict:
    if spec.encoding == ONEHOT_ENCODING:
        return {"from": "model state", "one_hot_of": "cell", "size": spec.obs_dim}
    az = alphazero_spec(spec.env)
    return {"from": az.source, "fields": list(az.fields), "divided_by": list(spec.obs_scale)}


def spec_from_sidecar(meta: dict, path: Any = "") -> NetSpec:
    """Rebuild the :class:`NetSpec` a sidecar describes."""
    try:
        layers = [int(n) for n in meta["layers"]]
        n_a = int(meta["n_actions"])
        if layers[-1] != n_a + 1:
            raise ValueError(f"last layer {layers[-1]} is not n_actions + 1 = {n_a + 1}")
        return NetSpec(
            env=str(meta["env"]),
            obs_dim=layers[0],
            n_actions=n_a,
            hidden=tuple(layers[1:-1]),
            encoding=str(meta["encoding"]),
            value_scale=float(meta["value_scale"]),
            obs_scale=tuple(float(v) for v in meta.get("obs_scale") or ()),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(path, f"sidecar does not describe an AlphaZero network ({e})") from None


def save_checkpoint(path: str | Path, net: PolicyValueNet, params: Any, meta: dict | None = None) -> tuple[Path, Path]:
    """Write ``<path>.pt`` (state_dict) and ``<path>.json`` (network fields + ``meta``); see
    :func:`agent.policies.checkpoints.save_checkpoint` (atomic, SHA-256 recorded)."""
    return ckpt.save_checkpoint(path, net.state_dict(), {**sidecar_fields(net, params), **(meta or {})})


def load_checkpoint(path: str | Path | None = None, env: str | None = None) -> tuple[PolicyValueNet, dict]:
    """``(network, sidecar)`` of an AlphaZero checkpoint (default: the shipped one of ``env``).

    ``torch.load(weights_only=True)``, SHA-256 and shape checks as in
    :func:`agent.policies.checkpoints.load_checkpoint`; raises :class:`CheckpointError`.
    """
    if path is None:
        if env is None:
            raise ParamError("path", "give a checkpoint path or an env")
        path = default_checkpoint(env)
    sd, meta = ckpt.load_checkpoint(path, env=env, kind=KIND)
    spec = spec_from_sidecar(meta, path)
    if spec.encoding != ONEHOT_ENCODING:
        try:
            _input(spec)
        except ParamError as e:
            raise CheckpointError(path, str(e)) from None
    net = PolicyValueNet(spec)
    try:
        net.load_state_dict(sd)
    except RuntimeError as e:
        raise CheckpointError(path, f"weights do not fit the sidecar's network ({str(e).splitlines()[0]})") from None
    net.eval()
    return net, meta


def make_planner(model: Any, net: PolicyValueNet, config: AlphaZeroConfig | None = None) -> AlphaZeroPlanner:
    """An :class:`AlphaZeroPlanner` over ``model`` (the up-to-date one), warmed up."""
    search = AlphaZeroSearch(model, net, config)
    search.warm_up()
    return AlphaZeroPlanner(search)


def load_planner(
    env: str, params: Any = None, path: str | Path | None = None, config: AlphaZeroConfig | None = None
) -> AlphaZeroPlanner:
    """The AlphaZero planner of ``env``: the network of ``path`` (default: the shipped checkpoint), trained
    on the stationary params, searching the model of ``params`` (default: stationary) — the paper's set-up,
    where transitions come from the up-to-date model."""
    from agent.envs import make_model

    net, meta = load_checkpoint(path, env=env)
    model = make_model(env, params if params is not None else default_params(env))
    tables = getattr(model, "tables", None)
    want = tables.n_cells if net.spec.encoding == ONEHOT_ENCODING and tables is not None else net.spec.obs_dim
    if net.spec.obs_dim != want or net.spec.n_actions != model.n_actions:
        shown = path if path is not None else default_checkpoint(env)
        raise CheckpointError(shown, f"the network takes {net.spec.obs_dim} inputs and has {net.spec.n_actions} "
                                     f"actions, the model needs {want} inputs and {model.n_actions} actions")
    return make_planner(model, net, config or search_config_of(meta))


def search_config_of(meta: dict) -> AlphaZeroConfig:
    """The evaluation search settings a sidecar records (``search_config``; defaults where absent)."""
    known = AlphaZeroConfig.__dataclass_fields__
    return AlphaZeroConfig(**{k: v for k, v in (meta.get("search_config") or {}).items() if k in known})
