"""A Stable-Baselines3 SAC checkpoint as a stale continuous policy, its networks exported for compiled code.

SB3's SAC squashes a Gaussian through ``tanh`` into [−1, 1] and scales that onto the action box; its critics take
the squashed action. :func:`load_sac` reads a ``.zip`` that ``SAC.save`` wrote (a user's own file: SB3 unpickles
its action space) and returns a :class:`SACPolicy`: the actor's mean network (``latent_pi`` then ``mu``) and the
first critic (``qf0``) packed as :func:`agent.policies.dqn.inference.pack_weights` packs the DQN, so that
:mod:`agent.search.continuous` evaluates them without torch, and the log-std head, from which
:meth:`SACPolicy.sample` draws candidate actions. :func:`save_policy` / :func:`load_policy` keep those networks as
numbers alone (``.npz``: what ships); :func:`train_sac` trains one on a stationary gymnasium env.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.policies.dqn.inference import forward, npz_layers, pack_weights, save_npz, torch_linears

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clamp of the log-std head


@dataclass(frozen=True)
class SACPolicy:
    """The exported networks of a SAC policy; actions are in the env's units, inside ``[low, high]``."""

    actor: tuple[np.ndarray, np.ndarray]  # packed: latent_pi, then mu (pre-tanh mean)
    critic: tuple[np.ndarray, np.ndarray]  # packed qf0: (observation, squashed action) -> Q
    latent: list[tuple[np.ndarray, np.ndarray]]  # latent_pi's layers, for the log-std head in numpy
    mu: tuple[np.ndarray, np.ndarray]
    log_std: tuple[np.ndarray, np.ndarray]
    low: np.ndarray
    high: np.ndarray
    gamma: float

    @property
    def obs_dim(self) -> int:
        return int(self.actor[1][0])

    @property
    def act_dim(self) -> int:
        return int(self.low.shape[0])

    def squash(self, pre: np.ndarray) -> np.ndarray:
        """A Gaussian draw (or its mean) before ``tanh`` as the action SAC takes, in the env's units."""
        return self.unsquash(np.tanh(pre))

    def unsquash(self, a: np.ndarray) -> np.ndarray:
        """A squashed action (in [−1, 1]) in the env's units."""
        return self.low + 0.5 * (a + 1.0) * (self.high - self.low)

    @classmethod
    def of(cls, latent: list[tuple[np.ndarray, np.ndarray]], mu: tuple[np.ndarray, np.ndarray],
           log_std: tuple[np.ndarray, np.ndarray], critic: list[tuple[np.ndarray, np.ndarray]], low: np.ndarray,
           high: np.ndarray, gamma: float) -> SACPolicy:
        """The policy of these layers (each ``(W, b)``), packed for compiled code."""
        return cls(actor=pack_weights([*latent, mu]), critic=pack_weights(critic), latent=latent, mu=mu,
                   log_std=log_std, low=np.asarray(low, np.float64), high=np.asarray(high, np.float64),
                   gamma=float(gamma))

    def _latent(self, obs: np.ndarray) -> np.ndarray:
        return np.maximum(forward(self.latent, np.asarray(obs, dtype=np.float64)), 0.0)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action at ``obs`` (what SB3's ``predict(deterministic=True)`` returns)."""
        return self.unsquash(np.tanh(self._latent(obs) @ self.mu[0].T + self.mu[1]))

    def gaussian(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mean and standard deviation, before ``tanh``, of the policy's Gaussian at ``obs``."""
        latent = self._latent(obs)
        mean = latent @ self.mu[0].T + self.mu[1]
        return mean, np.exp(np.clip(latent @ self.log_std[0].T + self.log_std[1], LOG_STD_MIN, LOG_STD_MAX))

    @functools.cached_property
    def _critic_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return _unpack(*self.critic)

    def q_values(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The critic's ``Q(obs, action)`` of each row (``obs`` ``(n, obs_dim)``, ``actions`` ``(n, act_dim)`` in
        the env's units, squashed to [−1, 1] as SB3's critic takes them), shape ``(n,)``."""
        squashed = 2.0 * (actions - self.low) / (self.high - self.low) - 1.0
        return forward(self._critic_layers, np.concatenate([obs, squashed], axis=-1))[..., 0]

    def sample(self, obs: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` actions drawn from the policy's squashed Gaussian at ``obs``, shape ``(n, act_dim)``."""
        mean, std = self.gaussian(obs)
        return self.unsquash(np.tanh(mean + std * rng.standard_normal((n, mean.shape[0]))))


def save_policy(policy: SACPolicy, path: str | Path) -> Path:
    """Write ``policy``'s networks to ``path`` (``.npz``, numbers only: loading it unpickles nothing; its folder made
    where missing)."""
    return save_npz(path, {"low": policy.low, "high": policy.high, "gamma": np.array(policy.gamma)},
                    {"latent": policy.latent, "critic": _unpack(*policy.critic), "mu": [policy.mu],
                     "log_std": [policy.log_std]})


def _unpack(flat: np.ndarray, sizes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The layers ``(W, b)`` that :func:`pack_weights` packed into ``(flat, sizes)``."""
    out, off = [], 0
    for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
        w = flat[off:off + n_in * n_out].reshape(n_in, n_out).T.copy()
        off += n_in * n_out
        out.append((w, flat[off:off + n_out].copy()))
        off += n_out
    return out


def load_policy(path: str | Path) -> Any:
    """A stale continuous policy: a ``.npz`` that :func:`save_policy` (or :func:`agent.policies.ppo.save_ppo`) wrote,
    or a Stable-Baselines3 SAC ``.zip`` (:func:`load_sac`). ParamError naming ``path`` where it is neither."""
    path = Path(path)
    if path.suffix != ".npz":
        return load_sac(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if "kind" in data and str(data["kind"]) == "ppo":
                from agent.policies.ppo import load_ppo_npz

                return load_ppo_npz(data)
            latent, critic = npz_layers(data, "latent"), npz_layers(data, "critic")
            mu, log_std = npz_layers(data, "mu")[0], npz_layers(data, "log_std")[0]
            low, high, gamma = np.asarray(data["low"]), np.asarray(data["high"]), float(data["gamma"])
    except (OSError, KeyError, IndexError, ValueError) as exc:
        raise ParamError("path", f"{path}: not a policy that save_policy wrote ({exc})") from exc
    return SACPolicy.of(latent, mu, log_std, critic, low, high, gamma)


#: SB3 SAC constructor keywords that ``sac_kwargs`` may set (``train_sac`` sets the env, seed and device itself).
SAC_KEYWORDS = frozenset({"learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma",
                          "train_freq", "gradient_steps", "action_noise", "optimize_memory_usage", "ent_coef",
                          "target_update_interval", "target_entropy", "policy_kwargs"})
_NOISES = {"ou": ("sigma", "theta", "dt"), "normal": ("sigma",)}


def check_sac_kwargs(sac_kwargs: Mapping[str, Any]) -> None:
    """ParamError naming ``sac`` where a keyword is not one of :data:`SAC_KEYWORDS` or ``action_noise`` is not
    ``{"kind": "ou" | "normal", "sigma": s, ...}`` (``theta``, ``dt`` for OU: SB3's defaults 0.15, 0.01)."""
    unknown = sorted(set(sac_kwargs) - SAC_KEYWORDS)
    if unknown:
        raise ParamError("sac", f"{unknown}: not SAC keywords train_sac accepts ({sorted(SAC_KEYWORDS)}; not gSDE's "
                                "use_sde: the export reads a log-std layer that gSDE replaces)")
    noise = sac_kwargs.get("action_noise")
    if noise is None:
        return
    kind = noise.get("kind") if isinstance(noise, Mapping) else None
    allowed = {"kind", *_NOISES[kind]} if isinstance(kind, str) and kind in _NOISES else None
    if allowed is None or "sigma" not in noise or set(noise) - allowed:
        raise ParamError("sac", f"action_noise={noise!r}: expected {{'kind': 'ou' | 'normal', 'sigma': s}} "
                                "(and for 'ou' optionally 'theta', 'dt')")


def _sac_objects(sac_kwargs: Mapping[str, Any], act_dim: int) -> dict[str, Any]:
    """``sac_kwargs`` as SB3's constructor takes them: ``action_noise`` made SB3's noise object (the same ``sigma``
    on each of the ``act_dim`` components)."""
    out = dict(sac_kwargs)
    noise = out.pop("action_noise", None)
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        extra = {k: float(v) for k, v in noise.items() if k in ("theta", "dt")}
        cls = OrnsteinUhlenbeckActionNoise if noise["kind"] == "ou" else NormalActionNoise
        out["action_noise"] = cls(np.zeros(act_dim), float(noise["sigma"]) * np.ones(act_dim), **extra)
    return out


def _make_sac(env: Any, steps: int, seed: int, net: tuple[int, ...], sac_kwargs: Mapping[str, Any]) -> Any:
    """SB3's SAC on ``env``: the defaults (64-64 nets, learning from step min(1000, steps)) under ``sac_kwargs``;
    ParamError naming ``sac`` where SB3 refuses them."""
    from stable_baselines3 import SAC

    check_sac_kwargs(sac_kwargs)
    try:
        extra = _sac_objects(sac_kwargs, int(np.prod(env.action_space.shape)))
        policy_kwargs = {"net_arch": list(net), **extra.pop("policy_kwargs", {})}
        extra.setdefault("learning_starts", min(1000, steps))
        return SAC("MlpPolicy", env, policy_kwargs=policy_kwargs, seed=seed, device="cpu", verbose=0, **extra)
    except (TypeError, ValueError, AssertionError) as exc:
        raise ParamError("sac", f"{dict(sac_kwargs)!r}: Stable-Baselines3's SAC refused them ({exc})") from exc


def train_sac(env_id: str, steps: int, seed: int, out: str | Path, net: tuple[int, ...] = (64, 64),
              sac_kwargs: Mapping[str, Any] | None = None, attrs: Mapping[str, float] | None = None,
              **gym_kwargs: Any) -> SACPolicy:
    """Train SB3's SAC on gymnasium's ``env_id`` (made with ``gym_kwargs``: the stationary env) for ``steps``
    steps from ``seed`` and write its networks to ``out`` (:func:`save_policy`) and what made them beside it
    (``.json``). ``sac_kwargs``: further SAC constructor keywords (JSON-able, :func:`check_sac_kwargs`); none gives
    the defaults the shipped Pendulum policy was trained with. ``attrs``: attributes set on the unwrapped env after
    it is made (params its constructor does not take: Pendulum's ``m``; a policy for a changed env, an oracle)."""
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)  # the same numbers on every machine's thread count
    start = time.perf_counter()
    sac_kwargs = dict(sac_kwargs or {})
    env = gym.make(env_id, **gym_kwargs)
    for key, value in (attrs or {}).items():
        if not hasattr(env.unwrapped, key):
            raise ParamError("attr", f"{env_id!r} has no attribute {key!r}")
        setattr(env.unwrapped, key, value)
    model = _make_sac(env, steps, seed, net, sac_kwargs)
    model.learn(total_timesteps=steps)
    policy = _from_model(model)
    path = save_policy(policy, out)
    extra = ((f", sac_kwargs={sac_kwargs!r}" if sac_kwargs else "") + (f", attrs={dict(attrs)!r}" if attrs else "")
             + (f", **{gym_kwargs!r}" if gym_kwargs else ""))
    meta = {"kind": "sac", "algorithm": "stable-baselines3 SAC", "env": env_id, "params": gym_kwargs,
            **({"sac": sac_kwargs} if sac_kwargs else {}), **({"attrs": dict(attrs)} if attrs else {}),
            "gamma": policy.gamma, "layers": [int(n) for n in policy.actor[1]], "steps": steps, "seed": seed,
            "train_wall_s": round(time.perf_counter() - start, 1),
            "command": f"agent.policies.sb3.train_sac({env_id!r}, {steps}, {seed}, {str(path)!r}{extra})"}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    return policy


def load_sac(path: str | Path) -> SACPolicy:
    """The SAC policy saved at ``path`` (a ``.zip`` of ``stable_baselines3.SAC.save``); ParamError naming ``path``
    where it is missing or not a SAC checkpoint with a box action space."""
    path = Path(path)
    if not path.exists() and not path.with_suffix(".zip").exists():
        raise ParamError("path", f"{path}: no such SAC checkpoint")
    try:
        from stable_baselines3 import SAC

        # the schedules are not needed to act; not unpickling them
        model = SAC.load(str(path), device="cpu",
                         custom_objects={"learning_rate": 0.0, "lr_schedule": lambda _: 0.0})
    except (ValueError, KeyError, RuntimeError, OSError, AttributeError) as exc:  # AttributeError: another algorithm's
        raise ParamError("path", f"{path}: not a Stable-Baselines3 SAC checkpoint ({exc})") from exc
    return _from_model(model)


def _from_model(model: Any) -> SACPolicy:
    """The exported networks of an SB3 SAC model."""
    policy = model.policy
    latent, mu, log_std = torch_linears(policy.actor.latent_pi), torch_linears(policy.actor.mu)[0], \
        torch_linears(policy.actor.log_std)[0]
    space = model.action_space
    return SACPolicy.of(latent, mu, log_std, torch_linears(policy.critic.qf0), space.low, space.high, model.gamma)


def stale_policy(name: str) -> Any:
    """The stale policy a spec's :class:`~agent.envs.continuous.BoxSpec` names: a path (an ``.npz`` of
    :func:`save_policy` or :func:`agent.policies.ppo.save_ppo`; an SB3 SAC ``.zip``, or a PPO ``.zip`` with its
    ``<stem>_vecnormalize.pkl`` beside it where it was trained with one) or the stem of one shipped in
    ``agent/checkpoints/``."""
    from agent.policies.checkpoints import CHECKPOINT_DIR

    path = Path(name) if ("/" in name or name.endswith((".npz", ".zip"))) else CHECKPOINT_DIR / f"{name}.npz"
    if path.suffix != ".zip":
        return load_policy(path)
    try:
        return load_sac(path)
    except ParamError:
        from agent.policies.ppo import load_ppo

        return load_ppo(path)


__all__ = ["SAC_KEYWORDS", "SACPolicy", "check_sac_kwargs", "load_policy", "load_sac", "save_policy", "stale_policy",
           "train_sac"]
