"""The stale Q-network: Double DQN trained on the stationary environment, and cheap numpy inference.

One file, top to bottom: observation encoding, hyper-parameters, the MLP, the replay buffer, greedy
evaluation, the training loop, and :class:`StaleQ` (the Q source PA-MCTS mixes in).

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
  per call instead of torch's tens to hundreds.
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numba import njit
from torch import nn

from agent.models import GAMMA, ParamError
from agent.seeding import seed_words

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


# ---------------------------------------------------------------------------------------------
# Numpy inference


def export_weights(state_dict: dict[str, torch.Tensor]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(W, b), ...]`` as float64 numpy arrays from an MLP state_dict (in order)."""
    t = [v.detach().cpu().double().numpy().copy() for v in state_dict.values()]
    return [(t[i], t[i + 1]) for i in range(0, len(t), 2)]


def pack_weights(weights: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """``(flat, sizes)``: per layer ``W.T`` (row i: the weights out of input i) then ``b``, in one float64 vector."""
    flat = np.concatenate([np.concatenate([w.T.ravel(), b]) for w, b in weights]).astype(np.float64)
    sizes = np.array([weights[0][0].shape[1], *(b.shape[0] for _, b in weights)], dtype=np.int64)
    return flat, sizes


@njit(cache=True)
def mlp_single(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """One input through the ReLU MLP packed by :func:`pack_weights` (compiled; no BLAS, no threads).

    numpy's ``W @ x`` on a 64x64 layer goes through OpenBLAS, which may wake its thread pool for a
    single matrix-vector product; on a busy machine that costs tens of µs. Here the inner loop runs
    over the outputs (independent sums, so it vectorises) and each output still adds its inputs in
    order 0..n_in-1.
    """
    n_layers = sizes.size - 1
    width = sizes.max()
    cur = np.empty(width)
    nxt = np.empty(width)
    cur[: sizes[0]] = x
    off = 0
    for layer in range(n_layers):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        bias = off + n_in * n_out
        for j in range(n_out):
            nxt[j] = flat[bias + j]
        for i in range(n_in):
            xi = cur[i]
            row = off + i * n_out
            for j in range(n_out):
                nxt[j] += flat[row + j] * xi
        if layer < n_layers - 1:
            for j in range(n_out):
                if nxt[j] < 0.0:
                    nxt[j] = 0.0
        off = bias + n_out
        cur, nxt = nxt, cur
    return cur[: sizes[n_layers]].copy()


def forward(weights: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """The MLP in numpy: ``x`` of shape (d,) or (n, d) -> Q of shape (n_actions,) or (n, n_actions)."""
    last = len(weights) - 1
    for i, (w, b) in enumerate(weights):
        x = x @ w.T + b
        if i < last:
            np.maximum(x, 0.0, out=x)
    return x


class StaleQ:
    """The stale Q source: ``q(state) -> np.ndarray`` of Q per action, computed without torch.

    ``state`` is a model state (what the planner passes). For one-hot encodings the network is a
    function of the cell only, so the Q of every cell is computed once (numpy) and a call is a
    table lookup; otherwise the exported float64 weights go through :func:`mlp_single` (numba,
    compiled and cached on disk, warmed up here).
    """

    def __init__(self, state_dict: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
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
        if self.encoding == "onehot-cell":
            self.table = forward(self.weights, np.eye(n_cells(env, params)))
            self.table.flags.writeable = False
            self._call = self._lookup
        else:
            self._flat, self._sizes = pack_weights(self.weights)
            self._encode = make_encoder(env, params)
            self._call = self._generic
            mlp_single(np.zeros(self._sizes[0]), self._flat, self._sizes)  # compile / load from cache now

    @classmethod
    def load(cls, env: str, path: Path | str | None = None) -> StaleQ:
        """Load ``path`` (default: the shipped checkpoint of ``env``); raises ``CheckpointError``."""
        from agent.policies.checkpoints import default_checkpoint, load_checkpoint

        sd, meta = load_checkpoint(path if path is not None else default_checkpoint(env), env=env, kind="dqn")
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


# ---------------------------------------------------------------------------------------------
# Greedy evaluation


def episode_limit(env: str, params: Any = None) -> int:
    """Steps after which an episode is cut off (the worlds' time limits)."""
    return int(_spec(env).make_model(params).max_steps)


def episode_seed(seed: int, *stream: int) -> int:
    return seed_words(seed, *stream)


def greedy_returns(
    env: str, q_fn: Callable[[Any], np.ndarray], episodes: int, seed: int, params: Any = None
) -> np.ndarray:
    """Undiscounted returns of the greedy policy ``argmax q_fn(world.model_state())``.

    Episode i resets the world from ``SeedSequence([seed, i])`` (as ``pamcts evaluate --seed`` does).
    """
    from agent.envs import make_world

    params = params if params is not None else _spec(env).default_params()
    world = make_world(env, params)
    limit = episode_limit(env, params)
    out = np.zeros(episodes)
    for i in range(episodes):
        world.reset(episode_seed(seed, i))
        total = 0.0
        while True:
            _, r, term, trunc = world.step(int(np.argmax(q_fn(world.model_state()))))
            total += r
            if term or trunc or world.t >= limit:
                break
        out[i] = total
    return out


def summarize(returns: np.ndarray) -> dict[str, Any]:
    """``{"mean", "stderr", "episodes", "returns"}`` of an array of returns."""
    r = np.asarray(returns, dtype=np.float64)
    return {
        "mean": float(r.mean()),
        "stderr": float(r.std(ddof=1) / math.sqrt(r.size)) if r.size > 1 and np.ptp(r) > 0 else 0.0,
        "episodes": int(r.size),
        "returns": r.tolist(),
    }


# ---------------------------------------------------------------------------------------------
# Training


@dataclass
class TrainResult:
    """A trained network: its ``state_dict`` (the selected one), and the sidecar fields so far."""

    state_dict: dict[str, torch.Tensor]
    meta: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)


ProgressFn = Callable[[dict[str, Any]], None]

#: Streams of ``SeedSequence([seed, stream, episode])``: training episodes, selection (screening)
#: episodes and the final re-selection's episodes — none of them the evaluation's (``EVAL_SEED``).
TRAIN_STREAM, SELECT_STREAM, RESELECT_STREAM = 1, 2, 3


def train(config: DQNConfig, seed: int = 0, progress: ProgressFn | None = None, report_every: int = 250,
          params: Any = None, init: dict[str, torch.Tensor] | None = None,
          max_wall_s: float | None = None) -> TrainResult:
    """Train Double DQN on ``config.env``; returns the best network by greedy evaluation.

    By default it trains from scratch on the stationary params. Fine-tuning (the paper's "re-train
    the stale DDQN on the changed environment"): ``params`` are the changed params, ``init`` the
    shipped network's weights, and ``max_wall_s`` stops the run after that many seconds (checked
    every step). ``progress``, if given, is called every ``report_every`` steps (and after each
    evaluation) with
    ``{"step", "steps", "steps_per_s", "episodes", "recent_return", "epsilon", "eval", "best_eval"}``.
    """
    from agent.envs import make_world

    cfg = config
    env = cfg.env
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
    params = params if params is not None else _spec(env).default_params()
    enc = make_encoder(env, params)
    layers = layer_sizes(env, cfg.hidden, params)
    online = mlp(layers)
    if init is not None:
        online.load_state_dict(init)
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.requires_grad_(False)
    opt = torch.optim.Adam(online.parameters(), lr=cfg.lr, fused=True)  # fused: ~30 % less overhead
    loss_fn = nn.functional.smooth_l1_loss if cfg.loss == "huber" else nn.functional.mse_loss
    buf = ReplayBuffer(cfg.buffer_size, layers[0])
    acting = export_weights(online.state_dict())  # numpy copy of the online net, refreshed after updates
    n_actions = layers[-1]
    limit = episode_limit(env, params)

    world = make_world(env, params)
    episode = 0
    world.reset(episode_seed(seed, TRAIN_STREAM, episode))
    obs = enc(world.model_state())
    ep_return, recent = 0.0, deque(maxlen=20)
    best: dict[str, Any] | None = None
    best_sd = copy.deepcopy(online.state_dict())
    top: list[tuple[float, int, dict[str, torch.Tensor]]] = []  # (screen mean, step, weights), best first
    history: list[dict[str, Any]] = []
    decay_steps = max(1, int(cfg.eps_fraction * cfg.steps))
    t0 = time.perf_counter()
    step = 0

    def report(eval_now: dict | None = None) -> None:
        if progress is not None:
            el = time.perf_counter() - t0
            progress(
                {
                    "step": step,
                    "steps": cfg.steps,
                    "steps_per_s": step / el if el > 0 else 0.0,
                    "episodes": episode,
                    "recent_return": float(np.mean(recent)) if recent else None,
                    "epsilon": eps,
                    "eval": eval_now,
                    "best_eval": None if best is None else best["mean"],
                }
            )

    while step < cfg.steps:
        eps = cfg.eps_end + (cfg.eps_start - cfg.eps_end) * max(0.0, 1.0 - step / decay_steps)
        if rng.random() < eps:
            action = int(rng.integers(n_actions))
        else:
            action = int(np.argmax(forward(acting, obs)))
        _, reward, term, trunc = world.step(action)
        step += 1
        next_obs = enc(world.model_state())
        buf.add(obs, action, reward, next_obs, term)  # truncation is not termination
        ep_return += reward
        obs = next_obs
        if term or trunc or world.t >= limit:
            recent.append(ep_return)
            ep_return = 0.0
            episode += 1
            world.reset(episode_seed(seed, TRAIN_STREAM, episode))
            obs = enc(world.model_state())

        if step >= cfg.learning_starts and step % cfg.train_every == 0:
            if cfg.lr_final is not None:
                frac = (step - cfg.learning_starts) / max(1, cfg.steps - cfg.learning_starts)
                for g in opt.param_groups:
                    g["lr"] = cfg.lr + (cfg.lr_final - cfg.lr) * frac
            for _ in range(cfg.gradient_steps):
                o, a, r, o2, d = buf.sample(rng, cfg.batch_size)
                with torch.no_grad():
                    a_star = online(o2).argmax(dim=1, keepdim=True)  # online net picks ...
                    q_next = target(o2).gather(1, a_star).squeeze(1)  # ... target net evaluates
                    y = r + cfg.gamma * (1.0 - d) * q_next
                q = online(o).gather(1, a.unsqueeze(1)).squeeze(1)
                loss = loss_fn(q, y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(online.parameters(), cfg.max_grad_norm)
                opt.step()
            acting = export_weights(online.state_dict())
        if step >= cfg.learning_starts and step % cfg.target_every == 0:
            with torch.no_grad():
                if cfg.tau >= 1.0:
                    target.load_state_dict(online.state_dict())
                else:
                    for pt, po in zip(target.parameters(), online.parameters(), strict=True):
                        pt.lerp_(po, cfg.tau)

        if step % cfg.eval_every == 0 or step == cfg.steps:
            w = export_weights(online.state_dict())
            rets = greedy_returns(
                env, lambda s, w=w: forward(w, enc(s)), cfg.eval_episodes, episode_seed(seed, SELECT_STREAM), params
            )
            last_eval = {
                "step": step,
                "mean": float(rets.mean()),
                "min": float(rets.min()),
                "wall_s": time.perf_counter() - t0,
            }
            history.append(last_eval)
            if best is None or last_eval["mean"] >= best["mean"]:
                best = last_eval
                best_sd = copy.deepcopy(online.state_dict())
            if cfg.reselect_top and (len(top) < cfg.reselect_top or last_eval["mean"] >= top[-1][0]):
                top.append((last_eval["mean"], step, copy.deepcopy(online.state_dict())))
                top.sort(key=lambda x: (-x[0], -x[1]))  # ties: the later network first
                del top[cfg.reselect_top:]
            report(last_eval)
            if cfg.target_return is not None and best["mean"] >= cfg.target_return:
                break
        elif step % report_every == 0:
            report()
        if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
            break

    reselect = None
    if top:
        # The screening's best is biased upwards (the maximum of noisy means): re-evaluate the best
        # few on many fresh episodes and keep the best of those.
        reselect = []
        for screen, at, sd in top:
            w = export_weights(sd)
            rets = greedy_returns(env, lambda s, w=w: forward(w, enc(s)), cfg.reselect_episodes,
                                  episode_seed(seed, RESELECT_STREAM), params)
            reselect.append({"step": at, "screen_mean": screen, "mean": float(rets.mean()),
                             "stderr": float(rets.std(ddof=1) / math.sqrt(len(rets))) if len(rets) > 1 else 0.0})
        pick = max(range(len(top)), key=lambda i: (reselect[i]["mean"], top[i][1]))
        best = next(h for h in history if h["step"] == top[pick][1])
        best_sd = top[pick][2]
    wall = time.perf_counter() - t0
    meta = {
        "kind": "dqn",
        "algorithm": "double-dqn",
        "env": env,
        "params": params.to_dict(),
        "gamma": cfg.gamma,
        "layers": layers,
        "activation": "relu",
        "encoding": encoding(env),
        "steps": step,
        "selected_step": best["step"] if best else step,
        "seed": int(seed),
        "train_wall_s": wall,
        "config": asdict(cfg),
        "selection": {"episodes": cfg.eval_episodes, "best": best, "history": history,
                      **({"reselect": {"episodes": cfg.reselect_episodes, "candidates": reselect}}
                         if reselect else {})},
        "torch_threads": torch.get_num_threads(),
    }
    return TrainResult(best_sd, meta, history)


__all__ = [
    "ONEHOT",
    "encoding",
    "DQNConfig",
    "ReplayBuffer",
    "StaleQ",
    "TrainResult",
    "default_config",
    "encode",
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
