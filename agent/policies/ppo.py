"""A Stable-Baselines3 PPO checkpoint (with its ``VecNormalize`` statistics) as a stale continuous policy.

SB3's PPO on a box action: a Gaussian whose mean is ``action_net(policy_net(obs))`` (``tanh`` hidden layers by
default), clipped to the action box when it acts, and a value ``value_net(value_net_mlp(obs))``; no critic of actions.
PA-MCTS needs ``Q_stale(s, a)``, so it takes ``r(s, a) + γ·V_stale(s')`` through one step of the up-to-date model
(:mod:`agent.search.batched`). Trained under ``VecNormalize``, the networks read normalised observations
(``clip((obs − mean) / sqrt(var + ε), ±clip_obs)``) and, with ``norm_reward``, the value predicts returns of rewards
divided by the return's standard deviation: :class:`PPOPolicy` normalises the observation itself and multiplies the
value back (``value_scale``), so that ``V`` is in the env's reward units, as ``Ḡ`` is.

:func:`load_ppo` reads a ``.zip`` and its ``VecNormalize`` ``.pkl`` (both unpickled by SB3: load only your own files);
:func:`save_ppo` / :func:`load_ppo_npz` keep the numbers alone (``.npz``, ``kind = "ppo"``: what ships);
:func:`train_ppo` trains one on a stationary gymnasium env.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.policies.dqn.inference import npz_layers, save_npz, torch_linears

ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


def _mlp(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray, activation: str) -> np.ndarray:
    """``layers`` on ``x`` (``(d,)`` or ``(n, d)``), ``activation`` after every layer but the last."""
    act = ACTIVATIONS[activation]
    for i, (w, b) in enumerate(layers):
        x = x @ w.T + b
        if i < len(layers) - 1:
            x = act(x)
    return x


@dataclass(frozen=True)
class PPOPolicy:
    """The exported networks of an SB3 PPO policy on a box action; actions in the env's units inside ``[low, high]``.

    ``actor``: ``policy_net``'s layers then ``action_net`` (the Gaussian's mean); ``value``: ``value_net``'s layers
    then the value head; ``log_std``: the Gaussian's state-independent log standard deviations; ``obs_mean`` /
    ``obs_var`` / ``clip_obs`` / ``epsilon``: ``VecNormalize``'s observation statistics (``obs_mean`` None: none);
    ``value_scale``: what turns the value head into the env's reward units."""

    actor: list[tuple[np.ndarray, np.ndarray]]
    value: list[tuple[np.ndarray, np.ndarray]]
    log_std: np.ndarray
    low: np.ndarray
    high: np.ndarray
    gamma: float
    activation: str = "tanh"
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    value_scale: float = 1.0

    @property
    def obs_dim(self) -> int:
        return int(self.actor[0][0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.low.shape[0])

    def _norm(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if self.obs_mean is None:
            return obs
        return np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)

    def squash(self, pre: np.ndarray) -> np.ndarray:
        """A Gaussian draw (or its mean) as the action SB3 takes: clipped into the box."""
        return np.clip(pre, self.low, self.high)

    def gaussian(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mean and standard deviation of the policy's Gaussian at ``obs``, before the clip."""
        mean = _mlp(self.actor, self._norm(obs), self.activation)
        return mean, np.broadcast_to(np.exp(self.log_std), mean.shape)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action at ``obs`` (what SB3's ``predict(deterministic=True)`` returns)."""
        return self.squash(_mlp(self.actor, self._norm(obs), self.activation))

    def values(self, obs: np.ndarray) -> np.ndarray:
        """``V_stale`` of each observation, in the env's reward units, shape ``(n,)`` (or a scalar for one)."""
        return self.value_scale * _mlp(self.value, self._norm(obs), self.activation)[..., 0]


def _activation(policy: Any) -> str:
    import torch

    fn = getattr(policy, "activation_fn", torch.nn.Tanh)
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    if fn not in names:
        raise ParamError("path", f"a PPO with the activation {fn.__name__}; accepted: Tanh, ReLU")
    return names[fn]


def from_sb3(model: Any, vec_normalize: Any = None) -> PPOPolicy:
    """The exported networks of an SB3 PPO ``model`` (and its ``VecNormalize``, or None)."""
    p = model.policy
    if getattr(p, "use_sde", False) or getattr(p, "squash_output", False):
        raise ParamError("path", "a PPO with gSDE or a squashed output is not exported; train it without")
    norm = {}
    if vec_normalize is not None and vec_normalize.norm_obs:
        norm = {"obs_mean": np.asarray(vec_normalize.obs_rms.mean, np.float64),
                "obs_var": np.asarray(vec_normalize.obs_rms.var, np.float64),
                "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}
    scale = (float(np.sqrt(vec_normalize.ret_rms.var + vec_normalize.epsilon))
             if vec_normalize is not None and vec_normalize.norm_reward else 1.0)
    space = model.action_space
    return PPOPolicy(actor=torch_linears(p.mlp_extractor.policy_net) + torch_linears(p.action_net),
                     value=torch_linears(p.mlp_extractor.value_net) + torch_linears(p.value_net),
                     log_std=p.log_std.detach().double().numpy().copy(), low=np.asarray(space.low, np.float64),
                     high=np.asarray(space.high, np.float64), gamma=float(model.gamma), activation=_activation(p),
                     value_scale=scale, **norm)


def load_ppo(path: str | Path, vec_normalize: str | Path | None = None) -> PPOPolicy:
    """The PPO saved at ``path`` (``PPO.save``'s ``.zip``) with the ``VecNormalize`` statistics saved at
    ``vec_normalize`` (None: ``<stem>_vecnormalize.pkl`` beside it where there is one, as the competition template
    names it). ParamError naming ``path`` / ``vec_normalize`` where one is missing or not such a file."""
    path = Path(path)
    if not path.exists():
        raise ParamError("path", f"{path}: no such PPO checkpoint")
    beside = path.with_name(f"{path.stem}_vecnormalize.pkl")
    norm_path = Path(vec_normalize) if vec_normalize is not None else (beside if beside.exists() else None)
    try:
        from stable_baselines3 import PPO

        model = PPO.load(str(path), device="cpu", custom_objects={"learning_rate": 0.0, "lr_schedule": lambda _: 0.0,
                                                                  "clip_range": lambda _: 0.2})
    except (ValueError, KeyError, RuntimeError, OSError) as exc:
        raise ParamError("path", f"{path}: not a Stable-Baselines3 PPO checkpoint ({exc})") from exc
    return from_sb3(model, None if norm_path is None else _vec_normalize(norm_path))


def _vec_normalize(path: Path) -> Any:
    import pickle

    if not path.exists():
        raise ParamError("vec_normalize", f"{path}: no such VecNormalize file")
    try:
        with path.open("rb") as f:
            return pickle.load(f)  # noqa: S301 - SB3's own format; the docstring says: your own files only
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ParamError("vec_normalize", f"{path}: not a VecNormalize file ({exc})") from exc


def save_ppo(policy: PPOPolicy, path: str | Path) -> Path:
    """Write ``policy`` to ``path`` (``.npz``, numbers only, ``kind = "ppo"``)."""
    arrays: dict[str, Any] = {"kind": np.array("ppo"), "activation": np.array(policy.activation),
                              "low": policy.low, "high": policy.high, "gamma": np.array(policy.gamma),
                              "log_std": policy.log_std, "value_scale": np.array(policy.value_scale),
                              "clip_obs": np.array(policy.clip_obs), "epsilon": np.array(policy.epsilon)}
    if policy.obs_mean is not None:
        arrays["obs_mean"], arrays["obs_var"] = policy.obs_mean, policy.obs_var
    return save_npz(path, arrays, {"actor": policy.actor, "value": policy.value})


def load_ppo_npz(data: Any) -> PPOPolicy:
    """The PPO of an opened ``.npz`` that :func:`save_ppo` wrote (KeyError where it is not one)."""
    norm = {"obs_mean": np.asarray(data["obs_mean"]), "obs_var": np.asarray(data["obs_var"])} if "obs_mean" in data \
        else {}
    return PPOPolicy(actor=npz_layers(data, "actor"), value=npz_layers(data, "value"),
                     log_std=np.asarray(data["log_std"]),
                     low=np.asarray(data["low"]), high=np.asarray(data["high"]), gamma=float(data["gamma"]),
                     activation=str(data["activation"]), clip_obs=float(data["clip_obs"]),
                     epsilon=float(data["epsilon"]), value_scale=float(data["value_scale"]), **norm)


def train_ppo(env_id: str, steps: int, seed: int, out: str | Path, normalize: bool = True,
              net: tuple[int, ...] = (64, 64), **gym_kwargs: Any) -> PPOPolicy:
    """Train SB3's PPO on gymnasium's ``env_id`` (made with ``gym_kwargs``: the stationary env), under
    ``VecNormalize`` where ``normalize``, for ``steps`` steps from ``seed``; write its networks to ``out``
    (:func:`save_ppo`) and what made them beside it (``.json``)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)  # the same numbers on every machine's thread count
    start = time.perf_counter()
    venv = DummyVecEnv([lambda: gym.make(env_id, **gym_kwargs)])
    venv = VecNormalize(venv) if normalize else venv
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": list(net)}, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps)
    policy = from_sb3(model, venv if normalize else None)
    path = save_ppo(policy, out)
    meta = {"kind": "ppo", "algorithm": "stable-baselines3 PPO", "env": env_id, "params": gym_kwargs,
            "gamma": policy.gamma, "normalize": normalize, "steps": steps, "seed": seed,
            "train_wall_s": round(time.perf_counter() - start, 1),
            "command": f"pamcts train ppo --gym-env {env_id} --steps {steps} --seed {seed}"
                       f"{'' if normalize else ' --no-normalize'} --out {path.with_suffix('')}"}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    return policy


__all__ = ["PPOPolicy", "from_sb3", "load_ppo", "load_ppo_npz", "save_ppo", "train_ppo"]
