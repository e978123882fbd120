"""What several ``pamcts`` commands share: the environment, budget, preset and α-sweep options, the EvalSpec of
the flags, and printing a result."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from agent.alpha import (
    DEFAULT_MAX_EPISODES,
    DEFAULT_TOLERANCE,
    MIN_SEARCHES,
    ROUND_SEARCHES,
    SCORES,
    SEARCH_TOTAL,
    SWEEP_ITERATIONS,
    TIE_RULES,
)
from agent.envs import PRESETS
from agent.envs import names as env_names
from agent.models import ParamError
from agent.models.base import Overrides

#: The ``--env`` of the command line being parsed (set by :func:`agent.cli.build_parser`), so that ``--set``'s
#: help can list that environment's keys.
CHOSEN_ENV: list[str | None] = [None]


def chosen_env(argv: list[str]) -> str | None:
    """The value of ``--env`` in ``argv`` (``--env X`` or ``--env=X``), or None."""
    for i, arg in enumerate(argv):
        if arg == "--env" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--env="):
            return arg.partition("=")[2]
    return None


def set_keys_help(what: str = "a parameter of the environment") -> str:
    """``--set``'s help: the keys of the chosen ``--env``, else those of every registered environment."""
    from agent.envs import get, specs

    env = CHOSEN_ENV[0]
    if env in env_names():
        return f"{what}; {env}'s keys: {', '.join(get(env).set_keys)} (repeatable)"
    return f"{what} (repeatable); the keys by env: " + "; ".join(
        f"{s.name}: {', '.join(s.set_keys)}" for s in specs())


def budget_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()  # one is required except for --method optimal (checked later)
    g.add_argument("--iterations", type=int, help="search iterations per decision")
    g.add_argument("--budget-ms", type=float, help="wall-clock budget per decision, milliseconds")


def env_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, choices=env_names())
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=set_keys_help("the evaluated (changed) parameters"))
    p.add_argument("--method", default="pamcts", choices=("mcts", "pamcts", "dqn", "alphazero", "optimal"),
                   help="pamcts (default); mcts: the search alone (α = 0); dqn: greedy on the stale DDQN (α = 1); "
                        "alphazero: PUCT with the shipped network; optimal: the exact optimum by value iteration on "
                        "the true params (tabular envs)")
    preset_args(p)
    p.add_argument("--q", dest="q_source", default="dqn", choices=("dqn", "stale-vi"),
                   help="the stale Q: the shipped DDQN (default) or value iteration on the stationary model")
    p.add_argument("--checkpoint", help="a DDQN (or AlphaZero) checkpoint instead of the shipped one")
    p.add_argument("--rollout", choices=("uniform", "paper", "stale-q"), default="uniform",
                   help="rollout policy (tabular for all but uniform): uniform random; paper = the hand-written "
                        "per-cell policy of the paper's code; stale-q = ε-greedy on the stale Q")
    p.add_argument("--alpha", help="PA-MCTS weight of the stale Q (0 = MCTS, 1 = greedy Q), or 'auto': run the "
                                   "α-selection sweep on the evaluated setting first (default: the env's preset's α, "
                                   "0 on tabular envs; the sweep where the preset has none)")
    p.add_argument("--c", type=float, help="UCB1 exploration constant (default: 50 cartpole / lunarlander, 3 "
                                           "frozenlake, 1 cliffwalking)")
    p.add_argument("--backup", choices=("mean", "bellman"),
                   help="averaged rollout returns (the paper's) or Bellman backups over the known model (tabular "
                        "envs; their default)")
    p.add_argument("--reuse", action=argparse.BooleanOptionalAction, default=None,
                   help="with --backup bellman: keep the search graph between the decisions of one episode "
                        "(default: on for tabular envs; the α sweep still searches afresh at every decision)")
    p.add_argument("--share", choices=("none", "cell-step", "cell"),
                   help="tabular only: share statistics between transpositions (default: cell, as the paper's "
                        "tabular code; none: a closed-loop tree)")
    p.add_argument("--gamma", type=float, help="the search's discount (default: 1 - 1e-5, the undiscounted episode "
                                               "return with a wait costing 1e-5 a step, with Bellman backups; else "
                                               "0.99, as the stale Q)")
    p.add_argument("--leaf", choices=("bound", "discounted", "rollout", "zero"),
                   help="with --backup bellman: the leaf estimate (default: discounted, the exact value of the same "
                        "problem at the search's discount; bound: the all-outcomes determinization)")
    p.add_argument("--max-depth", type=int, metavar="D",
                   help="the search's depth cap, tree and rollout (default: the env's search config's, 500 on most)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def preset_args(p: argparse.ArgumentParser) -> None:
    """``--preset`` / ``--paper``: which configuration the options left out come from."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=PRESETS, default="best",
                   help="best (default): the environment's best measured search and α sweep; paper: the paper's "
                        "faithful algorithm (UCT with averaged rollout returns, α scored by simulated episodes)")
    g.add_argument("--paper", dest="preset", action="store_const", const="paper", help="the same as --preset paper")


def sweep_args(p: argparse.ArgumentParser, iterations_flag: bool = False) -> None:
    """The α-sweep options (select-alpha names its iterations --iterations; evaluate --sweep-iterations)."""
    p.add_argument("--grid", help="α grid: START:STOP:STEP or a comma list (default 0:1:0.05, or the env's preset's)")
    names = ("--iterations", "--sweep-iterations") if iterations_flag else ("--sweep-iterations",)
    p.add_argument(*names, dest="sweep_iterations", type=int,
                   help=f"iterations per decision in the sweep (default {SWEEP_ITERATIONS}, or the env's preset's)")
    p.add_argument("--sweep-episodes", type=int, help="episodes per α per halving round (default 8, or the env's "
                                                      "preset's)")
    p.add_argument("--horizon", type=int, help="steps per simulated episode (default 200, or the env's preset's; at "
                                               "most evaluate's --max-steps)")
    p.add_argument("--time-budget", type=float, help="stop the sweep after this many seconds")
    p.add_argument("--ties", choices=TIE_RULES,
                   help="how α the sweep cannot tell apart are picked: best (the best mean, ties to the larger α) or "
                        "smallest (the smallest α not clearly worse); default: the env's preset's")
    p.add_argument("--no-halving", action="store_true", help="score every α on every episode")
    p.add_argument("--racing", type=float, metavar="Z",
                   help="prune only α clearly worse than the leader (paired differences more than Z standard "
                        "errors below 0) and double the episodes each round, instead of halving")
    p.add_argument("--max-episodes", type=int,
                   help=f"with --racing: at most this many episodes per α (default {DEFAULT_MAX_EPISODES})")
    p.add_argument("--score", choices=SCORES,
                   help="how α are scored: episodes (simulated returns, the paper's design), margin (simulated "
                        "rewards weighted by the model's distance from failure: cartpole), tables (tabular models: "
                        "exact evaluation of PA-MCTS's sampled per-cell action distribution on the model's "
                        "tables) or auto (tables where the model has them, else margin where it has one, else "
                        "episodes); default: the env's preset's (docs/defaults.md)")
    p.add_argument("--searches", type=int,
                   help=f"with --score tables: searches per reachable cell, in one round (default: adaptive "
                        f"rounds, {ROUND_SEARCHES} a cell first, then more where the choice is still open, at "
                        f"most the one-round default: {SEARCH_TOTAL} spread over the reachable cells, at least "
                        f"{MIN_SEARCHES} each)")
    p.add_argument("--tolerance", type=float,
                   help="with --score tables and adaptive searches: stop once no α can be more than this "
                        f"(in return units) better than the leader (default {DEFAULT_TOLERANCE})")


def grid(text: str) -> list[float]:
    try:
        if ":" in text:
            a, b, step = (float(x) for x in text.split(":"))
            n = int(round((b - a) / step))
            return [round(a + i * step, 10) for i in range(n + 1)]
        return [float(x) for x in text.split(",")]
    except (ValueError, ZeroDivisionError):
        raise ParamError("grid", f"{text!r}: expected START:STOP:STEP or a comma list") from None


def sweep_given(args: argparse.Namespace) -> dict[str, Any]:
    """The α-sweep options given on the command line (None: the preset's, else the sweep's default)."""
    return {"grid": grid(args.grid) if args.grid else None, "iterations": args.sweep_iterations,
            "episodes": args.sweep_episodes, "horizon": args.horizon, "time_budget_s": args.time_budget,
            "halving": False if args.no_halving else None, "racing": args.racing, "max_episodes": args.max_episodes,
            "score": args.score, "searches": args.searches, "tolerance": args.tolerance, "ties": args.ties}


def alpha_arg(text: str | None) -> float | str | None:
    if text is None or text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise ParamError("alpha", f"{text!r}: expected a number in [0, 1] or 'auto'") from None


def eval_spec(args: argparse.Namespace):
    """The EvalSpec of a command's flags; options left out stay None, so the preset fills them in."""
    from agent.experiments.evaluate import EvalSpec

    method = getattr(args, "method", "pamcts")
    if getattr(args, "alpha", None) == "auto" and method != "pamcts":
        raise ParamError("alpha", "'auto' needs --method pamcts")
    return EvalSpec(env=args.env, sets=Overrides.parse(args.set).as_dict(), method=method,
                    alpha=alpha_arg(getattr(args, "alpha", None)), iterations=getattr(args, "iterations", None),
                    budget_ms=getattr(args, "budget_ms", None), episodes=getattr(args, "episodes", 1),
                    seed=args.seed, c=args.c, share=getattr(args, "share", None),
                    max_depth=getattr(args, "max_depth", None),
                    max_steps=getattr(args, "max_steps", None), q_source=args.q_source, checkpoint=args.checkpoint,
                    rollout=args.rollout, backup=args.backup, gamma=args.gamma, reuse=getattr(args, "reuse", None),
                    leaf=getattr(args, "leaf", None), preset=args.preset, sweep=sweep_given(args))


def report_sweep(result: dict) -> None:
    """The α-selection line on stderr (ties said)."""
    sweep = result.get("alpha_selection")
    if sweep is not None:
        tie = "; a tie: every α within 1 s.e. of the best" if sweep["tie"] else ""
        print(f"α-selection: α = {sweep['alpha']} in {sweep['wall_s']:.2f} s ({sweep['score']} score{tie})",
              file=sys.stderr)


def print_result(result: dict, as_json: bool, skip: tuple[str, ...] = ()) -> None:
    if as_json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        if k not in skip:
            print(f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")


__all__ = ["CHOSEN_ENV", "alpha_arg", "chosen_env", "set_keys_help", "budget_args", "env_args", "eval_spec", "grid",
           "preset_args", "print_result", "report_sweep", "sweep_args", "sweep_given"]
