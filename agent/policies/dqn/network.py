"""The stale Q's DQN: the hyper-parameters, the MLP and the replay buffer."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from agent.models import GAMMA, ParamError
from agent.policies.dqn.encoding import _spec, n_actions, obs_dim

# ---------------------------------------------------------------------------------------------
# Hyper-parameters


@dataclass(frozen=True)
class DQNConfig:
    """Everything that defines a training run except the seed. ``steps`` counts environment steps."""

    env: str
    hidden: tuple[int, ...] = (64, 64)
    steps: int = 50_000
    lr: float = 1e-3
    lr_final: float | None = None  # anneal the learning rate linearly to this by the last step (None: constant)
    batch_size: int = 64
    buffer_size: int = 50_000
    learning_starts: int = 1_000
    train_every: int = 1  # env steps between training phases
    gradient_steps: int = 1  # updates per training phase
    target_every: int = 500  # env steps between target-network syncs
    tau: float = 1.0  # 1 = hard copy; < 1 = Polyak averaging at every sync
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.2  # ε decays linearly over this fraction of `steps`
    loss: str = "huber"  # or "mse"
    max_grad_norm: float | None = None  # clip the gradient norm (None: Huber already bounds it)
    eval_every: int = 5_000  # env steps between greedy model-selection evaluations
    eval_episodes: int = 10
    target_return: float | None = None  # stop once the selection evaluation's mean reaches this
    reselect_top: int = 0  # keep this many best-screened networks and re-evaluate them at the end (0: off)
    reselect_episodes: int = 100  # fresh held-out episodes of that final re-evaluation
    gamma: float = GAMMA

    def __post_init__(self) -> None:
        _spec(self.env)  # a ParamError naming the known environments
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if not self.hidden or min(self.hidden) < 1:
            raise ParamError("hidden", f"{self.hidden!r}: need at least one layer of >= 1 units")
        for name in (
            "steps",
            "batch_size",
            "buffer_size",
            "train_every",
            "gradient_steps",
            "target_every",
            "eval_every",
            "eval_episodes",
            "reselect_episodes",
        ):
            if int(getattr(self, name)) < 1:
                raise ParamError(name, f"{getattr(self, name)!r} is outside the accepted range [1, inf)")
        if not 0 <= int(self.reselect_top) <= 100:
            raise ParamError("reselect_top", f"{self.reselect_top!r} is outside the accepted range [0, 100]")
        if self.loss not in ("huber", "mse"):
            raise ParamError("loss", f"{self.loss!r}; accepted: huber, mse")
        if not 0.0 < self.tau <= 1.0:
            raise ParamError("tau", f"{self.tau!r} is outside the accepted range (0, 1]")
        if self.gamma != GAMMA:
            raise ParamError("gamma", f"{self.gamma!r}: the stale Q must use the search's discount {GAMMA}")


def default_config(env: str, **overrides: Any) -> DQNConfig:
    """The shipped configuration of ``env`` with ``overrides`` (e.g. ``steps=2000``)."""
    return DQNConfig(env=env, **{**_spec(env).stale_q.dqn, **overrides})


# ---------------------------------------------------------------------------------------------
# Network, replay buffer


def layer_sizes(env: str, hidden: Sequence[int], params: Any = None) -> list[int]:
    """``[input, *hidden, n_actions]``."""
    return [obs_dim(env, params), *(int(h) for h in hidden), n_actions(env, params)]


def mlp(layers: Sequence[int]) -> nn.Sequential:
    """Linear-ReLU-...-Linear; its state_dict keys are ``0.weight, 0.bias, 2.weight, ...``."""
    mods: list[nn.Module] = []
    for i in range(len(layers) - 1):
        mods.append(nn.Linear(layers[i], layers[i + 1]))
        if i < len(layers) - 2:
            mods.append(nn.ReLU())
    return nn.Sequential(*mods)


class ReplayBuffer:
    """Fixed-size ring buffer of transitions in numpy arrays; ``terminated`` excludes truncation."""

    def __init__(self, capacity: int, dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, dim), np.float32)
        self.next_obs = np.zeros((capacity, dim), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.pos = 0
        self.size = 0

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool) -> None:
        i = self.pos
        self.obs[i], self.actions[i], self.rewards[i] = obs, action, reward
        self.next_obs[i], self.terminated[i] = next_obs, terminated
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, n: int) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size, size=n)
        return (
            torch.from_numpy(self.obs[idx]),
            torch.from_numpy(self.actions[idx]),
            torch.from_numpy(self.rewards[idx]),
            torch.from_numpy(self.next_obs[idx]),
            torch.from_numpy(self.terminated[idx]),
        )
