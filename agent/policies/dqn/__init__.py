"""The stale Q-network: Double DQN trained on the stationary environment, and cheap numpy inference.

One module per job: ``encoding`` (model state → network input), ``network`` (hyper-parameters, the MLP, the
replay buffer), ``inference`` (numpy inference and :class:`StaleQ`, the Q source PA-MCTS mixes in),
``evaluation`` (greedy episodes), ``training`` (the training loop); this package re-exports them.

* **Same return as the search.** Discount ``GAMMA`` (0.99, as the search uses) and the worlds'
  rewards (the registry's world, :func:`agent.envs.make_world`), so ``Q(s, a)`` and the search's ``Ḡ(s, a)``
  estimate the same discounted return. Time-limit truncation is not termination: a truncated
  transition is stored as non-terminal and bootstraps from the next state.
* **Same input as the planner.** The network reads :func:`encode` of a *model* state (what the
  planner passes to ``q_fn``); training computes it from ``world.model_state()`` after every step.
  Encodings: CartPole the 4 floats ``(x, x_dot, theta, theta_dot)`` as they are
  (``"cartpole-state4"``); FrozenLake and Cliff a one-hot of the cell (``"onehot-cell"``; the move
  count is left out: the optimal action does not depend on it and truncation is non-terminal);
  LunarLander gymnasium's 8-dim observation (``"lunarlander-obs8"``, the model's ``state_vector``).
* **Double DQN.** ``y = r + γ (1 - terminated) Q_target(s', argmax_a Q_online(s', a))``, Huber
  loss (or MSE), Adam (optionally with a linearly annealed learning rate), optional gradient-norm
  clipping, a target network synchronised every ``target_every`` env steps (hard copy, or Polyak
  averaging with ``tau < 1``), ε-greedy exploration decayed linearly.
* **Model selection.** Every ``eval_every`` steps the greedy policy is evaluated on held-out episode
  seeds; the best network so far (ties: the later one) is the result. Training may stop early
  once that evaluation reaches ``target_return``. With ``reselect_top`` = K, the K best-screened
  networks are re-evaluated at the end on ``reselect_episodes`` fresh episodes and the best of those
  wins: the maximum of ~100 noisy 20-episode screening means is biased upwards.
* **Seeded.** ``torch.manual_seed(seed)``, one ``numpy.random.Generator`` for exploration and replay
  sampling, and episode seeds from ``SeedSequence([seed, stream, episode])``; with one torch thread
  the same seed gives bit-identical weights.
* **Inference without torch.** :class:`StaleQ` evaluates the exported float64 weights in a small
  numba loop over numpy arrays (tabular encodings: a precomputed per-cell numpy table), a few µs
  per call instead of torch's tens to hundreds, on the weights' ``.npz`` export: torch is imported only by
  ``network`` and ``training``, whose names this package loads when first used.
"""

from __future__ import annotations

from agent.models import ParamError
from agent.policies.dqn.encoding import ONEHOT, encode, encoding, make_encoder, obs_dim
from agent.policies.dqn.evaluation import episode_limit, episode_seed, greedy_returns, summarize
from agent.policies.dqn.inference import StaleQ, export_weights, forward, load_stale_q, mlp_single, pack_weights

#: The names of the modules that import torch, loaded on first use (``from agent.policies.dqn import train``).
_TORCH_NAMES = {name: "network" for name in ("DQNConfig", "ReplayBuffer", "default_config", "layer_sizes", "mlp")}
_TORCH_NAMES.update({name: "training" for name in ("RESELECT_STREAM", "SELECT_STREAM", "TRAIN_STREAM", "TrainResult",
                                                   "train")})


def __getattr__(name: str) -> object:
    module = _TORCH_NAMES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"{__name__}.{module}"), name)

__all__ = [
    "DQNConfig",
    "ONEHOT",
    "ParamError",
    "RESELECT_STREAM",
    "ReplayBuffer",
    "SELECT_STREAM",
    "StaleQ",
    "TRAIN_STREAM",
    "TrainResult",
    "default_config",
    "encode",
    "encoding",
    "episode_limit",
    "episode_seed",
    "export_weights",
    "forward",
    "greedy_returns",
    "layer_sizes",
    "load_stale_q",
    "make_encoder",
    "mlp",
    "mlp_single",
    "obs_dim",
    "pack_weights",
    "summarize",
    "train",
]
