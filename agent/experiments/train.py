"""``pamcts train dqn``: train the stale Double DQN of an environment, evaluate it, save the checkpoint.

    pamcts train dqn --env ENV [--set KEY=VALUE ...] [--steps N] [--seed S] [--out PATH] [--eval-episodes E]
                     [--no-progress]

Training runs on the stationary parameters of the environment, or on the problem ``--set`` gives
(a FrozenLake map, ``--set map=4x4``; a Cliff size, ``--set rows=5 --set cols=20``; any other key
of the environment), with the per-environment configuration of its spec (``stale_q.dqn``);
``--steps`` replaces its step budget. The sidecar records the params, so the checkpoint loads as
the stale Q of that map or size (``--checkpoint PATH``) and is refused elsewhere. The result
is evaluated greedily (numpy inference, the path PA-MCTS uses) over E episodes seeded like
``pamcts evaluate --seed 0`` and written to ``PATH.pt`` + ``PATH.json`` (default ``runs/dqn_<env>``;
``--out agent/checkpoints/dqn_<env>`` regenerates the shipped checkpoint). A progress bar on stderr
shows steps/s and the recent return; the summary is printed and the last stdout line is the sidecar as
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from agent.envs import names as env_names
from agent.models import ParamError

#: Seed of the final evaluation's episodes (``SeedSequence([EVAL_SEED, i])``, as ``pamcts evaluate --seed 0``).
EVAL_SEED = 0


def train_dqn(
    env: str,
    steps: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
    eval_episodes: int = 30,
    sets: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Train, evaluate over ``eval_episodes`` greedy episodes and save; returns the sidecar (plus ``paths``).

    ``steps`` (default: the environment's configured budget) caps environment steps; ``out`` is the
    checkpoint path without suffix (default: ``runs/dqn_ENV``; pass ``agent/checkpoints/dqn_ENV`` to replace
    the shipped one); ``sets``: ``--set`` strings of the problem to train on (default: the stationary
    params), recorded in the sidecar.
    """
    from agent.envs import get
    from agent.policies import dqn
    from agent.policies.checkpoints import default_checkpoint, load_checkpoint, save_checkpoint

    if eval_episodes < 1:
        raise ParamError("eval_episodes", f"{eval_episodes!r} is outside the accepted range [1, inf)")
    params = get(env).make_params(sets)
    cfg = dqn.default_config(env) if steps is None else dqn.default_config(env, steps=int(steps))
    # Default: runs/dqn_ENV in the working directory — never silently overwrite a shipped checkpoint.
    out = Path(out) if out is not None else Path("runs") / default_checkpoint(env, "dqn").stem
    bar = _Bar(progress, cfg.steps, env)
    try:
        result = dqn.train(cfg, seed, progress=bar.update, params=params)
    finally:
        bar.close()
    q = dqn.StaleQ(result.state_dict, result.meta)
    t0 = time.perf_counter()
    returns = dqn.greedy_returns(env, q, eval_episodes, EVAL_SEED, params)
    meta = dict(result.meta)
    meta["eval"] = {
        **dqn.summarize(returns),
        "seed": EVAL_SEED,
        "policy": "greedy",
        "inference": "numpy",
        "wall_s": time.perf_counter() - t0,
    }
    pt, side = save_checkpoint(out, result.state_dict, meta)
    _, meta = load_checkpoint(pt, env=env, kind="dqn")  # what was written, sha256 included
    return {**meta, "paths": {"weights": str(pt), "sidecar": str(side)}}


class _Bar:
    """A rich progress bar on stderr fed by :func:`agent.policies.dqn.train`'s progress reports."""

    def __init__(self, enabled: bool, total: int, env: str) -> None:
        self.p = None
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.p = Progress(
            TextColumn(f"dqn {env}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(file=sys.stderr),
        )
        self.task = self.p.add_task("train", total=total, rate="", info="")
        self.p.start()

    def update(self, d: dict[str, Any]) -> None:
        if self.p is None:
            return
        recent = "-" if d["recent_return"] is None else f"{d['recent_return']:.4g}"
        best = "-" if d["best_eval"] is None else f"{d['best_eval']:.4g}"
        self.p.update(
            self.task,
            completed=d["step"],
            rate=f"{d['steps_per_s']:,.0f} steps/s",
            info=f"ε {d['epsilon']:.2f}  recent return {recent}  best greedy eval {best}",
        )

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train dqn`` to the CLI's subparsers; returns the ``train`` parser."""
    tr = subparsers.add_parser("train", help="train a stale Q-network on the stationary environment")
    kinds = tr.add_subparsers(dest="kind", required=True)
    dq = kinds.add_parser(
        "dqn",
        help="Double DQN (torch), saved as PATH.pt + PATH.json",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    dq.add_argument("--env", required=True, choices=env_names())
    dq.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="the problem to train on (e.g. frozenlake map=4x4, cliffwalking rows=5 cols=20; "
                         "default: the stationary params)")
    dq.add_argument("--steps", type=int, help="environment steps (default: the env's configured budget)")
    dq.add_argument("--seed", type=int, default=0)
    dq.add_argument("--out", help="path without suffix (default runs/dqn_ENV; agent/checkpoints/dqn_ENV: the "
                                  "shipped one)")
    dq.add_argument("--eval-episodes", type=int, default=30, help="greedy evaluation episodes (default 30)")
    dq.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return tr


def run_train(args: argparse.Namespace) -> int:
    """Run ``train dqn``; prints a summary, then the sidecar as one JSON line. Exit 2 on a bad value."""
    from agent.models.base import Overrides
    from agent.policies.checkpoints import CheckpointError

    if args.kind != "dqn":
        print(f"pamcts: error: unknown model kind {args.kind!r}; accepted: dqn", file=sys.stderr)
        return 2
    try:
        if args.steps is not None and args.steps < 1:
            raise ParamError("steps", f"{args.steps!r} is outside the accepted range [1, inf)")
        res = train_dqn(
            args.env, args.steps, args.seed, args.out, progress=not args.no_progress, eval_episodes=args.eval_episodes,
            sets=Overrides.parse(getattr(args, "set", None)).as_dict(),
        )
    except (ParamError, CheckpointError) as e:
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    ev = res["eval"]
    print(f"{'env':>14}: {res['env']}")
    print(f"{'params':>14}: {json.dumps(res['params'])}")
    print(f"{'layers':>14}: {res['layers']}")
    print(f"{'steps':>14}: {res['steps']} (selected at {res['selected_step']})")
    print(f"{'train wall s':>14}: {res['train_wall_s']:.1f}")
    print(f"{'greedy return':>14}: {ev['mean']:.4g} ± {ev['stderr']:.2g} over {ev['episodes']} episodes")
    print(f"{'checkpoint':>14}: {res['paths']['weights']}")
    slim = {k: v for k, v in res.items() if k != "selection"}
    slim["eval"] = {k: v for k, v in ev.items() if k != "returns"}
    print(json.dumps(slim))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry: ``python -m agent.experiments.train train dqn --env ENV ...`` (= ``pamcts train ...``)."""
    ap = argparse.ArgumentParser(prog="pamcts")
    add_train_parser(ap.add_subparsers(dest="cmd", required=True))
    return run_train(ap.parse_args(argv))


__all__ = ["EVAL_SEED", "add_train_parser", "main", "run_train", "train_dqn"]


if __name__ == "__main__":
    sys.exit(main())
