"""``pamcts evaluate``: play episodes with MCTS / PA-MCTS and report the mean return."""

from __future__ import annotations

import argparse
from typing import Any

from agent.cli.common import budget_args, env_args, eval_spec, print_result, report_sweep, sweep_args
from agent.models import ParamError


def add_parser(sub: Any) -> None:
    """The ``evaluate`` command."""
    ev = sub.add_parser("evaluate", help="play episodes with MCTS / PA-MCTS and report the mean return")
    env_args(ev)
    budget_args(ev)
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--workers", type=int, help="spawned worker processes / Ray CPUs (default: all cores)")
    ev.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray tasks (pip install -e '.[ray]'); the same numbers")
    ev.add_argument("--address", help="Ray cluster address (default: start a local one)")
    ev.add_argument("--max-steps", type=int, help="the run's step limit (default: the env's): the world cuts the "
                                                  "episode there, and the search, the α sweep and the printed optimum "
                                                  "plan for it")
    ev.add_argument("--change-at", type=int, metavar="STEP", action=_ChangeAt, dest="changes",
                    help="the world changes in the middle of each episode at STEP (repeatable): the --change "
                         "KEY=VALUE given after it take effect there")
    ev.add_argument("--change", metavar="KEY=VALUE", action=_Change, dest="changes",
                    help="a key of the change at the last --change-at (repeatable); the agent plans on it (and "
                         "sweeps α for it, as the daemon does) --tell-after steps later")
    ev.add_argument("--drift", action="append", metavar="KEY=RATE[@N]",
                    help="instead of changes: the world's params drift, moved at the start of every step (every N-th: "
                         "@N) by RATE, or by a random walk of step SD (KEY=walk:SD), as pamcts simulator --drift; the "
                         "agent is told each new value --tell-after steps later (repeatable)")
    ev.add_argument("--tell-after", type=int, default=0, metavar="D",
                    help="steps between a change and the agent planning on it (default 0: told at once, as the "
                         "noise-model detector tells the daemon)")
    sweep_args(ev)


class _ChangeAt(argparse.Action):
    """``--change-at STEP``: a new change point; the ``--change``s after it belong to it."""

    def __call__(self, parser: Any, ns: argparse.Namespace, value: Any, option: str | None = None) -> None:
        ns.changes = [*(ns.changes or []), (value, {})]


class _Change(argparse.Action):
    """``--change KEY=VALUE``: a key of the last ``--change-at``'s change."""

    def __call__(self, parser: Any, ns: argparse.Namespace, value: Any, option: str | None = None) -> None:
        if not ns.changes:
            parser.error("--change needs a --change-at STEP before it")
        key, eq, val = str(value).partition("=")
        if not eq or not key:
            parser.error(f"--change {value!r}: expected KEY=VALUE")
        ns.changes[-1][1][key] = val


def changes_of(args: argparse.Namespace) -> tuple[tuple[int, dict[str, str]], ...]:
    """The changes given on the command line, as ``EvalSpec.changes``."""
    changes = tuple((step, dict(sets)) for step, sets in (getattr(args, "changes", None) or []))
    if any(not sets for _, sets in changes):
        raise ParamError("change", "a --change-at STEP needs at least one --change KEY=VALUE after it")
    return changes


def run(args: argparse.Namespace) -> int:
    """Evaluate; the α-selection line on stderr, the result on stdout."""
    from dataclasses import replace

    from agent.experiments.evaluate import evaluate

    spec = replace(eval_spec(args), changes=changes_of(args), tell_after=args.tell_after,
                   drift=tuple(args.drift or ()))
    result = evaluate(spec, workers=args.workers, backend=args.backend, address=args.address)
    report_sweep(result)
    print_result(result, args.json, skip=("returns", "alpha_selection", "phases"))
    if not args.json and "phases" in result:
        print_phases(result["phases"])
    return 0


def print_phases(phases: list[dict]) -> None:
    """One line per phase: from which step, its params, α and the return collected in it."""
    for ph in phases:
        print(f"{'from step ' + str(ph['from_step']):>20}: return {ph['mean_return']:.4g} ± {ph['stderr']:.2g}  "
              f"α {ph['alpha']}  ({ph['episodes_reaching']} episodes reached it)  {ph['params']}")
