"""``pamcts train alphazero``: self-play AlphaZero on the stationary environment, evaluate it, save it.

    pamcts train alphazero --env ENV [--iterations N] [--seed S] [--out PATH] [--simulations K]
                           [--eval-episodes E] [--eval-iterations M] [--max-wall-s T] [--no-progress]

ENV is a registered environment whose spec has AlphaZero settings (``EnvSpec.alphazero``). Training
plays self-play episodes with PUCT on the stationary model (``agent.envs.default_params``) and fits the
policy / value network to the root visit distributions and the discounted returns
(:func:`agent.policies.alphazero.train`, the spec's settings through
:func:`~agent.policies.alphazero.default_train_config`; ``--iterations`` is the number of self-play +
training rounds, ``--simulations`` the PUCT iterations per self-play decision). The result is evaluated
in the environment's world with M PUCT iterations per decision, the most-visited action, over E full
episodes (default: the spec's ``eval_episodes``) seeded like ``pamcts evaluate --seed 0``, and written
to ``PATH.pt`` + ``PATH.json`` (default: the shipped ``agent/checkpoints/az_<env>``). A progress bar on
stderr; the summary is printed and the last stdout line is the sidecar as one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from agent.envs import default_params, make_model, make_params
from agent.models import ParamError

#: Seed of the final evaluation's episodes (``SeedSequence([EVAL_SEED, i])``, as ``pamcts evaluate --seed 0``).
EVAL_SEED = 0

#: PUCT iterations per decision in the final evaluation (the paper's AlphaZero used <= 100).
EVAL_ITERATIONS = 100


def evaluate_alphazero(
    env: str,
    net: Any,
    iterations: int = EVAL_ITERATIONS,
    episodes: int = 10,
    seed: int = EVAL_SEED,
    sets: dict[str, str] | None = None,
    config: Any = None,
    progress: Any = None,
) -> dict[str, Any]:
    """Play ``episodes`` episodes in the world of ``env`` (params from ``sets``; default stationary).

    Each decision runs ``iterations`` PUCT iterations on the model of those params and takes the
    most-visited action; episode i resets the world from ``SeedSequence([seed, i])`` and decision k
    searches with ``SeedSequence([seed, i, k])`` (:func:`agent.experiments.evaluate.run_episode`).
    ``progress`` is called with each episode's result. Returns the summary with the returns.
    """
    from agent.experiments.evaluate import EvalSpec, run_episode
    from agent.policies.alphazero import make_planner

    spec = EvalSpec(env=env, sets=dict(sets or {}), iterations=int(iterations), episodes=int(episodes), seed=seed)
    spec.validate()
    planner = make_planner(make_model(env, make_params(env, spec.sets)), net, config)
    t0 = time.perf_counter()
    results = []
    for i in range(spec.episodes):
        results.append(run_episode(spec, planner, i))
        if progress is not None:
            progress(results[-1])
    returns = np.array([r["return"] for r in results], dtype=np.float64)
    ms = np.concatenate([np.asarray(r["decision_ms"]) for r in results])
    return {
        "iterations_per_decision": int(iterations),
        "decision": "most-visited root action",
        "episodes": int(returns.size),
        "seed": int(seed),
        "params": make_params(env, spec.sets).to_dict(),
        "mean": float(returns.mean()),
        "stderr": float(returns.std(ddof=1) / math.sqrt(returns.size)) if returns.size > 1 else 0.0,
        "returns": returns.tolist(),
        "mean_decision_ms": float(ms.mean()),
        "p99_decision_ms": float(np.percentile(ms, 99)),
        "wall_s": time.perf_counter() - t0,
    }


def train_alphazero(
    env: str,
    iterations: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
    *,
    simulations: int | None = None,
    eval_episodes: int | None = None,
    eval_iterations: int = EVAL_ITERATIONS,
    max_wall_s: float | None = None,
) -> dict[str, Any]:
    """Train AlphaZero on ``env``'s stationary params, evaluate and save; returns the sidecar (plus ``paths``).

    ``iterations``: self-play + training rounds (default per environment); ``out``: checkpoint path
    without suffix (default :func:`agent.policies.alphazero.default_checkpoint`); ``max_wall_s``: stop
    self-play after the first round that ends past this many seconds (recorded as ``stopped_early``).
    """
    import torch

    from agent.policies import alphazero as az

    settings = az.alphazero_spec(env)  # refuses an environment without AlphaZero
    eval_episodes = settings.eval_episodes if eval_episodes is None else int(eval_episodes)
    if eval_episodes < 1:
        raise ParamError("eval_episodes", f"{eval_episodes!r} is outside the accepted range [1, inf)")
    if not 1 <= eval_iterations <= 100_000:
        raise ParamError("eval_iterations", f"{eval_iterations!r} is outside the accepted range [1, 100000]")
    tcfg = az.default_train_config(env, iterations)
    if simulations is not None:
        if not 1 <= simulations <= 100_000:
            raise ParamError("simulations", f"{simulations!r} is outside the accepted range [1, 100000]")
        tcfg = az.TrainConfig(**{**asdict(tcfg), "simulations": int(simulations)})
    out = Path(out) if out is not None else az.default_checkpoint(env)
    search_cfg = az.AlphaZeroConfig(c_puct=tcfg.c_puct, normalize=tcfg.normalize)  # evaluation: no root noise
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    params = default_params(env)
    model = make_model(env, params)
    bar = _Bar(progress, env, tcfg.iterations, eval_episodes)
    try:
        t0 = time.perf_counter()
        net, log = az.train(env, model, tcfg, seed, on_iteration=bar.train_update, max_wall_s=max_wall_s)
        train_wall = time.perf_counter() - t0
        bar.start_eval()
        ev = evaluate_alphazero(
            env, net, eval_iterations, eval_episodes, EVAL_SEED, config=search_cfg, progress=bar.eval_update
        )
    finally:
        bar.close()
        torch.set_num_threads(threads)
    meta = {
        "steps": log["grad_steps"],
        "env_steps": log["env_steps"],
        "self_play_episodes": log["episodes"],
        "seed": int(seed),
        "train_wall_s": train_wall,
        "train_config": asdict(tcfg),
        "search_config": asdict(search_cfg),
        "rounds_done": len(log["iterations"]),
        "max_wall_s": max_wall_s,
        "stopped_early": log["stopped_early"],
        "history": log["iterations"],
        "eval": ev,
        "torch_threads": 1,
    }
    pt, side = az.save_checkpoint(out, net, params, meta)
    _, meta = az.load_checkpoint(pt, env=env)  # what was written, sha256 included
    return {**meta, "paths": {"weights": str(pt), "sidecar": str(side)}}


class _Bar:
    """rich progress on stderr: training rounds, then evaluation episodes."""

    def __init__(self, enabled: bool, env: str, iterations: int, episodes: int) -> None:
        self.p = None
        self.sum = 0.0
        self.n = 0
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.p = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            console=Console(file=sys.stderr),
        )
        self.env, self.episodes = env, episodes
        self.train_task = self.p.add_task(f"az {env} train", total=iterations, info="")
        self.p.start()

    def train_update(self, it: int, row: dict) -> None:
        if self.p is not None:
            self.p.update(
                self.train_task,
                completed=it + 1,
                info=f"return {row['mean_return']:.4g} loss π {row['policy_loss']:.3f} v {row['value_loss']:.4f}",
            )

    def start_eval(self) -> None:
        if self.p is not None:
            self.eval_task = self.p.add_task(f"az {self.env} eval", total=self.episodes, info="")

    def eval_update(self, res: dict) -> None:
        self.sum += res["return"]
        self.n += 1
        if self.p is not None:
            self.p.update(self.eval_task, advance=1, info=f"mean return {self.sum / self.n:.4g}")

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``alphazero`` to the ``train`` command's kinds; returns the ``alphazero`` parser.

    ``subparsers`` is the ``train`` parser's sub-parsers action (the ``kinds`` of
    :func:`agent.experiments.train.add_train_parser`) or the ``train`` :class:`argparse.ArgumentParser`
    itself (its sub-parsers action is found, or created with ``dest="kind"``).
    """
    if isinstance(subparsers, argparse.ArgumentParser):
        acts = [a for a in subparsers._actions if isinstance(a, argparse._SubParsersAction)]
        subparsers = acts[0] if acts else subparsers.add_subparsers(dest="kind", required=True)
    from agent.envs import specs  # not agent.policies.alphazero: the CLI's start-up must not import torch

    az = subparsers.add_parser(
        "alphazero",
        help="AlphaZero (PUCT self-play), saved as PATH.pt + PATH.json",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    az.add_argument("--env", required=True, choices=tuple(s.name for s in specs() if s.alphazero is not None))
    az.add_argument("--iterations", type=int, help="self-play + training rounds (default: per environment)")
    az.add_argument("--seed", type=int, default=0)
    az.add_argument("--out", help="checkpoint path without suffix (default: the shipped agent/checkpoints/az_ENV)")
    az.add_argument("--simulations", type=int, help="PUCT iterations per self-play decision (default: per env)")
    az.add_argument("--eval-episodes", type=int, help="final evaluation episodes (default: per environment)")
    az.add_argument(
        "--eval-iterations",
        type=int,
        default=EVAL_ITERATIONS,
        help=f"PUCT iterations per decision in the final evaluation (default {EVAL_ITERATIONS})",
    )
    az.add_argument("--max-wall-s", type=float, help="stop self-play after the round that ends past T seconds")
    az.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    az.set_defaults(run=run_train)
    return az


def run_train(args: argparse.Namespace) -> int:
    """Run ``train alphazero``; prints a summary, then the sidecar as one JSON line. Exit 2 on a bad value."""
    from agent.policies.checkpoints import CheckpointError

    try:
        if args.iterations is not None and args.iterations < 0:
            raise ParamError("iterations", f"{args.iterations!r} is outside the accepted range [0, inf)")
        res = train_alphazero(
            args.env,
            args.iterations,
            args.seed,
            args.out,
            progress=not args.no_progress,
            simulations=args.simulations,
            eval_episodes=args.eval_episodes,
            eval_iterations=args.eval_iterations,
            max_wall_s=args.max_wall_s,
        )
    except (ParamError, CheckpointError) as e:
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    ev = res["eval"]
    tc = res["train_config"]
    print(f"{'env':>16}: {res['env']}")
    print(f"{'layers':>16}: {res['layers']}")
    print(
        f"{'self-play':>16}: {res.get('rounds_done', tc['iterations'])} rounds x {tc['episodes_per_iter']} episodes, "
        f"{tc['simulations']} simulations per decision, {res['env_steps']} env steps, {res['steps']} grad steps"
    )
    print(f"{'train wall s':>16}: {res['train_wall_s']:.1f}")
    print(
        f"{'eval return':>16}: {ev['mean']:.4g} ± {ev['stderr']:.2g} over {ev['episodes']} episodes "
        f"({ev['iterations_per_decision']} iterations per decision, most-visited action)"
    )
    print(f"{'eval wall s':>16}: {ev['wall_s']:.1f} ({ev['mean_decision_ms']:.2f} ms per decision)")
    print(f"{'checkpoint':>16}: {res['paths']['weights']}")
    slim = {k: v for k, v in res.items() if k != "history"}
    slim["eval"] = {k: v for k, v in ev.items() if k != "returns"}
    print(json.dumps(slim))
    return 0


__all__ = [
    "EVAL_ITERATIONS",
    "EVAL_SEED",
    "add_train_parser",
    "evaluate_alphazero",
    "run_train",
    "train_alphazero",
]
