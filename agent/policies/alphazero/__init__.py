"""AlphaZero baseline: a policy + value network, PUCT search over a generative model, self-play training.

One module per job: ``network`` (the net, the encoding, numpy inference), ``search`` (PUCT and the planner),
``training`` (self-play), ``checkpoints`` (files and planners built from them); this package re-exports them.

* :class:`PolicyValueNet` — torch MLP (5 hidden ReLU layers by default) with a softmax policy head over
  the actions and a scalar value head (one linear layer with n_actions + 1 outputs, so the state_dict is
  a plain MLP chain for :mod:`agent.policies.checkpoints`). The value head predicts the discounted return
  (γ = 0.99) divided by the environment's ``value_scale``, so that targets are O(1).
* Observation encoding from **model** states (:func:`encode`): a one-hot of the cell for tabular models,
  else the environment's encoder divided by its ``obs_scale``.
* Every per-environment setting (encoding, network width, value scale, self-play settings, exploring
  starts, evaluation episodes) is the ``alphazero`` field of the environment's registered spec
  (:class:`agent.envs.spec.AlphaZeroSpec`); an environment without one has no AlphaZero.
* :class:`AlphaZeroSearch` — PUCT (``argmax Q̂ + c·P(s,a)·sqrt(N(s))/(1+N(s,a))`` with Q̂ min-max
  normalised over the tree, MuZero style; unvisited actions take the node's mean value). A new leaf is
  evaluated by the network (priors + value, no rollout); discounted returns with the rewards along the
  path are backed up. Closed loop over chance outcomes: children are keyed by ``model.key(next_state)``,
  transitions come from the model passed in (the up-to-date one). Inference runs in numpy on weights
  exported once from torch (a cached table per cell for the tabular models, a per-state cache for
  the others).
* The decision is the **most-visited** root action (AlphaZero's rule): :func:`decide_action` on a
  result, or :class:`AlphaZeroPlanner`, a drop-in :class:`~agent.pamcts.Planner` that decides by visits.
  ``SearchResult.values`` stays the honest mean return per root action (NaN where unvisited).
* :func:`train` — self-play on the stationary model (Dirichlet noise at the root, temperature for the
  first moves), targets = root visit distribution and the discounted return: Monte Carlo (bootstrapped by
  the network where a self-play episode is cut at its cap) or n-step returns bootstrapped with the search
  value, Adam on cross-entropy + MSE, optionally from exploring starts (:func:`default_train_config`).
* :func:`save_checkpoint` / :func:`load_checkpoint` — state_dict ``.pt`` plus a JSON sidecar, through
  :mod:`agent.policies.checkpoints` (kind ``alphazero``; shipped as ``agent/checkpoints/az_<env>``).
"""

from __future__ import annotations

from agent.errors import CheckpointError
from agent.policies.alphazero.checkpoints import (
    default_checkpoint,
    load_checkpoint,
    load_planner,
    make_planner,
    save_checkpoint,
    search_config_of,
)
from agent.policies.alphazero.network import (
    NetSpec,
    NumpyEvaluator,
    PolicyValueNet,
    alphazero_spec,
    available_envs,
    default_spec,
    encode,
)
from agent.policies.alphazero.search import AlphaZeroConfig, AlphaZeroPlanner, AlphaZeroSearch, decide_action
from agent.policies.alphazero.training import (
    Episode,
    TrainConfig,
    default_train_config,
    episode_targets,
    self_play_episode,
    train,
)

__all__ = [
    "AlphaZeroConfig",
    "AlphaZeroPlanner",
    "AlphaZeroSearch",
    "CheckpointError",
    "Episode",
    "NetSpec",
    "NumpyEvaluator",
    "PolicyValueNet",
    "TrainConfig",
    "alphazero_spec",
    "available_envs",
    "decide_action",
    "default_checkpoint",
    "default_spec",
    "default_train_config",
    "encode",
    "episode_targets",
    "load_checkpoint",
    "load_planner",
    "make_planner",
    "save_checkpoint",
    "search_config_of",
    "self_play_episode",
    "train",
]
