"""The ``pamcts`` command: one thin CLI over the library (argument parsing and printing only)."""

from __future__ import annotations

import argparse
import json
import sys

from agent.models import ENVS, ParamError
from agent.models.base import Overrides


def _budget_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()  # one is required except for --method optimal (checked later)
    g.add_argument("--iterations", type=int, help="search iterations per decision")
    g.add_argument("--budget-ms", type=float, help="wall-clock budget per decision, milliseconds")


def _env_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, choices=ENVS)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="changed parameter (cartpole gravity/masspole, frozenlake p or slip=P,Q1,Q2, "
                        "cliffwalking p, lunarlander wind_power)")
    p.add_argument("--method", default="mcts", choices=("mcts", "pamcts", "optimal"),
                   help="optimal: the exact optimum by value iteration on the true params (tabular envs)")
    p.add_argument("--alpha", type=float, help="PA-MCTS weight of the stale Q (0 = MCTS, 1 = greedy Q)")
    p.add_argument("--c", type=float, help="UCB1 exploration constant (default: 50 cartpole, 1 tabular)")
    p.add_argument("--share", choices=("none", "cell-step", "cell"),
                   help="tabular only: share statistics between transpositions (default: none, a closed-loop tree)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pamcts", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    ev = sub.add_parser("evaluate", help="play episodes with MCTS / PA-MCTS and report the mean return")
    _env_args(ev)
    _budget_args(ev)
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--workers", type=int, help="spawned worker processes (default: all cores)")
    ev.add_argument("--max-steps", type=int, help="cap on episode length (default: the env's limit)")

    be = sub.add_parser("bench", help="time D consecutive decisions in one process")
    _env_args(be)
    _budget_args(be)
    be.add_argument("--decisions", type=int, default=200)

    bo = sub.add_parser("bounds", help="the paper's bounds (Theorem 1, Corollary 2.3) against exact values")
    bo.add_argument("--env", required=True, choices=("frozenlake", "cliffwalking"))
    bo.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    bo.add_argument("--delta", type=float, default=0.01, help="bound on the MCTS estimate error δ")
    bo.add_argument("--json", action="store_true")

    sc = sub.add_parser("schema", help="write the JSON Schema of every wire message")
    sc.add_argument("--out", default="schemas/json", help="output directory (default: schemas/json)")

    de = sub.add_parser("demo", help="an agent planning on CartPole whose gravity changes mid-episode")
    de.add_argument("--steps", type=int, default=300)
    de.add_argument("--change-at", type=int, default=100)
    de.add_argument("--gravity", type=float, default=50.0)
    de.add_argument("--budget-ms", type=float, default=20.0)
    de.add_argument("--seed", type=int, default=0)
    return ap


def _spec(args: argparse.Namespace):
    from agent.experiments.evaluate import EvalSpec

    return EvalSpec(env=args.env, sets=Overrides.parse(args.set).as_dict(), method=args.method, alpha=args.alpha,
                    iterations=args.iterations, budget_ms=args.budget_ms,
                    episodes=getattr(args, "episodes", 1), seed=args.seed, c=args.c, share=args.share,
                    max_steps=getattr(args, "max_steps", None))


def _print(result: dict, as_json: bool, skip: tuple[str, ...] = ()) -> None:
    if as_json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        if k not in skip:
            print(f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cmd == "evaluate":
            from agent.experiments.evaluate import evaluate

            spec = _spec(args)
            spec.validate()
            _print(evaluate(spec, workers=args.workers), args.json, skip=("returns",))
        elif args.cmd == "bench":
            from agent.experiments.bench import bench

            spec = _spec(args)
            if args.decisions < 1:
                raise ParamError("decisions", f"{args.decisions!r} is outside the accepted range [1, inf)")
            _print(bench(spec, args.decisions), args.json)
        elif args.cmd == "bounds":
            from agent.experiments.bounds import bounds, format_bounds

            res = bounds(args.env, Overrides.parse(args.set).as_dict(), delta=args.delta)
            print(json.dumps(res) if args.json else format_bounds(res))
        elif args.cmd == "schema":
            from schemas import write_json_schemas

            for path in write_json_schemas(args.out):
                print(path)
        elif args.cmd == "demo":
            from agent.experiments.demo import demo

            demo(steps=args.steps, change_at=args.change_at, gravity=args.gravity, budget_ms=args.budget_ms,
                 seed=args.seed)
    except ParamError as e:
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
