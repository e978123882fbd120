"""The ``pamcts`` command: one thin CLI over the library (argument parsing and printing only)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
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


def _budget_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()  # one is required except for --method optimal (checked later)
    g.add_argument("--iterations", type=int, help="search iterations per decision")
    g.add_argument("--budget-ms", type=float, help="wall-clock budget per decision, milliseconds")


def _env_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, choices=env_names())
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="changed parameter (cartpole gravity/masspole, frozenlake p or slip=P,Q1,Q2, "
                        "cliffwalking p, lunarlander wind_power)")
    p.add_argument("--method", default="pamcts", choices=("mcts", "pamcts", "dqn", "alphazero", "optimal"),
                   help="pamcts (default); mcts: the search alone (α = 0); dqn: greedy on the stale DDQN (α = 1); "
                        "alphazero: PUCT with the shipped network; optimal: the exact optimum by value iteration on "
                        "the true params (tabular envs)")
    _preset_args(p)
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
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _preset_args(p: argparse.ArgumentParser) -> None:
    """``--preset`` / ``--paper``: which configuration the options left out come from."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=PRESETS, default="best",
                   help="best (default): the environment's best measured search and α sweep; paper: the paper's "
                        "faithful algorithm (UCT with averaged rollout returns, α scored by simulated episodes)")
    g.add_argument("--paper", dest="preset", action="store_const", const="paper", help="the same as --preset paper")


def _sweep_args(p: argparse.ArgumentParser, iterations_flag: bool = False) -> None:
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


def _grid(text: str) -> list[float]:
    try:
        if ":" in text:
            a, b, step = (float(x) for x in text.split(":"))
            n = int(round((b - a) / step))
            return [round(a + i * step, 10) for i in range(n + 1)]
        return [float(x) for x in text.split(",")]
    except (ValueError, ZeroDivisionError):
        raise ParamError("grid", f"{text!r}: expected START:STOP:STEP or a comma list") from None


def _sweep_given(args: argparse.Namespace) -> dict[str, Any]:
    """The α-sweep options given on the command line (None: the preset's, else the sweep's default)."""
    return {"grid": _grid(args.grid) if args.grid else None, "iterations": args.sweep_iterations,
            "episodes": args.sweep_episodes, "horizon": args.horizon, "time_budget_s": args.time_budget,
            "halving": False if args.no_halving else None, "racing": args.racing, "max_episodes": args.max_episodes,
            "score": args.score, "searches": args.searches, "tolerance": args.tolerance, "ties": args.ties}


def _sweep(args: argparse.Namespace) -> dict:
    """``select-alpha``: the α sweep of the setting, searched as ``evaluate`` would search it."""
    from agent.envs import make_params
    from agent.experiments.evaluate import sweep_alpha

    spec = replace(_spec(args), iterations=1)  # the sweep searches with its own iterations (spec.sweep)
    spec.validate()
    res = sweep_alpha(spec)
    return {"env": spec.env, "params": make_params(spec.env, spec.sets).to_dict(), **res.to_dict()}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pamcts", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    ev = sub.add_parser("evaluate", help="play episodes with MCTS / PA-MCTS and report the mean return")
    _env_args(ev)
    _budget_args(ev)
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--workers", type=int, help="spawned worker processes / Ray CPUs (default: all cores)")
    ev.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray tasks (pip install -e '.[ray]'); the same numbers")
    ev.add_argument("--address", help="Ray cluster address (default: start a local one)")
    ev.add_argument("--max-steps", type=int, help="the run's step limit (default: the env's): the world cuts the "
                                                  "episode there, and the search, the α sweep and the printed optimum "
                                                  "plan for it")
    _sweep_args(ev)

    be = sub.add_parser("bench", help="time D consecutive decisions in one process")
    _env_args(be)
    _budget_args(be)
    be.add_argument("--decisions", type=int, default=200)
    _sweep_args(be)

    bo = sub.add_parser("bounds", help="the paper's bounds (Theorem 1, Corollary 2.3) against exact values")
    bo.add_argument("--env", required=True, choices=env_names(), help="a tabular environment")
    bo.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    bo.add_argument("--delta", type=float, default=0.01, help="bound on the MCTS estimate error δ")
    bo.add_argument("--json", action="store_true")

    sa = sub.add_parser("select-alpha", help="pick α by a quick low-iteration PA-MCTS sweep on the changed model")
    sa.add_argument("--env", required=True, choices=env_names())
    sa.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    _sweep_args(sa, iterations_flag=True)
    sa.add_argument("--backup", choices=("mean", "bellman"),
                    help="the swept search: averaged rollout returns (the paper's) or Bellman backups (tabular; their "
                         "default)")
    sa.add_argument("--gamma", type=float, help="the search's discount (default: 1 - 1e-5 with Bellman backups, "
                                                "else 0.99)")
    _preset_args(sa)
    sa.add_argument("--rollout", choices=("uniform", "paper", "stale-q"), default="uniform",
                    help="the swept search's rollout policy (see evaluate --rollout)")
    sa.add_argument("--c", type=float, help="the swept search's UCB1 constant (default: per environment)")
    sa.add_argument("--q", dest="q_source", default="dqn", choices=("dqn", "stale-vi"),
                    help="the stale Q: the DDQN checkpoint, or value iteration on the stationary model (tabular)")
    sa.add_argument("--checkpoint", help="stale DDQN checkpoint (default: the shipped one, if it fits the problem)")
    sa.add_argument("--max-steps", type=int, help="the run's step limit (default: the env's); the sweep plans for it")
    sa.add_argument("--seed", type=int, default=0)
    sa.add_argument("--json", action="store_true")

    from agent.cli.health import add_health_parser
    from agent.cli.nodes import add_node_parsers
    from agent.experiments.train import add_train_parser

    add_node_parsers(sub)
    from agent.cli.status import add_status_parser

    add_status_parser(sub)
    add_health_parser(sub)
    from agent.cli.record import add_record_parsers

    add_record_parsers(sub)
    from agent.cli.dashboard import add_dashboard_parser

    add_dashboard_parser(sub)
    from agent.experiments.train_alphazero import add_train_parser as add_az_parser

    add_az_parser(add_train_parser(sub))

    rp = sub.add_parser("reproduce", help="the paper's Table 1, figures, runtime table and noisy-model experiment")
    rp.add_argument("--out", default="results", help="output folder (default results/); finished cells are kept")
    rp.add_argument("--quick", action="store_true", help="a minutes-long subset with the same code paths")
    rp.add_argument("--only", action="append", metavar="ENV",
                    help="only this environment of the paper's grid (repeatable)")
    rp.add_argument("--workers", type=int, help="worker processes / Ray CPUs (default: all cores)")
    rp.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray tasks (pip install -e '.[ray]')")
    rp.add_argument("--address", help="Ray cluster address (default: start a local one)")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    rp.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    en = sub.add_parser("envs", help="the registered environments: --set keys, tabular or not, plannable by the daemon")
    en.add_argument("--json", action="store_true", help="one JSON object per environment")
    en.add_argument("--check", nargs="*", metavar="ENV",
                    help="check these specs (none named: every one) with agent.envs.check_spec: params that "
                         "round-trip, a pure step, tables that sum to 1, a wire codec that decodes what it "
                         "encodes; exit code 1 if one fails")

    sc = sub.add_parser("schema", help="write the JSON Schema of every wire message")
    sc.add_argument("--out", default="schemas/json", help="output directory (default: schemas/json)")

    de = sub.add_parser("demo", help="the three nodes on an embedded Zenoh topology, with a change mid-run")
    de.add_argument("--env", default="cartpole", help="an environment the daemon plans from the wire "
                    "(default cartpole; its spec's example change is injected)")
    de.add_argument("--duration", type=float, default=30.0, help="seconds; the change comes at one third (then up to "
                    "120 s more, until the α of the change is published)")
    de.add_argument("--run", default="demo")
    de.add_argument("--listen", action="append", metavar="EP", help="extra endpoint so outside peers can join")
    de.add_argument("--topology", choices=("peer", "router"), default="peer")
    de.add_argument("--json-summary", action="store_true", help="print the summary as one JSON line")
    de.add_argument("--period-ms", type=float, default=50.0)
    de.add_argument("--drift", action="append", metavar="KEY=RATE[@N]",
                    help="a drifting world instead of one change (as pamcts simulator --drift; repeatable)")
    de.add_argument("--nsgym", metavar="SCENARIO", help="NS-Gym's own env as the world (as pamcts simulator "
                    "--nsgym; the nsgym extra): lake, lake-slow, lake-fast, cart, cart-fast or cliff; sets --env")
    de.add_argument("--single-process", action="store_true",
                    help="instead: one process, CartPole whose gravity changes mid-episode (no Zenoh)")
    de.add_argument("--steps", type=int, default=300)
    de.add_argument("--change-at", type=int, default=100)
    de.add_argument("--gravity", type=float, default=50.0)
    de.add_argument("--budget-ms", type=float, default=20.0)
    de.add_argument("--rt-priority", type=int, metavar="N",
                    help="the simulator and the agent under SCHED_FIFO at N (needs root or CAP_SYS_NICE; default: the "
                         "normal policy, which measured better beside other busy processes on 2 cores)")
    de.add_argument("--seed", type=int, default=0)
    de.add_argument("--record", metavar="FILE.mcap", help="record the demo's run to this MCAP file (pamcts report)")
    de.add_argument("--dashboard", action="store_true", help="serve the live page (pamcts dashboard) too; "
                    "prints its URL")
    de.add_argument("--dashboard-port", type=int, default=8080, metavar="P", help="its port (default 8080; 0: free)")
    de.add_argument("--config", metavar="TOML", help="run config file (or PAMCTS_CONFIG): run, env, period_ms, "
                    "budget_ms, seed and [demo] duration, topology; flags override it")
    return ap


def _alpha(text: str | None) -> float | str | None:
    if text is None or text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise ParamError("alpha", f"{text!r}: expected a number in [0, 1] or 'auto'") from None


def _spec(args: argparse.Namespace):
    """The EvalSpec of a command's flags; options left out stay None, so the preset fills them in."""
    from agent.experiments.evaluate import EvalSpec

    method = getattr(args, "method", "pamcts")
    if getattr(args, "alpha", None) == "auto" and method != "pamcts":
        raise ParamError("alpha", "'auto' needs --method pamcts")
    return EvalSpec(env=args.env, sets=Overrides.parse(args.set).as_dict(), method=method,
                    alpha=_alpha(getattr(args, "alpha", None)), iterations=getattr(args, "iterations", None),
                    budget_ms=getattr(args, "budget_ms", None), episodes=getattr(args, "episodes", 1),
                    seed=args.seed, c=args.c, share=getattr(args, "share", None),
                    max_steps=getattr(args, "max_steps", None), q_source=args.q_source, checkpoint=args.checkpoint,
                    rollout=args.rollout, backup=args.backup, gamma=args.gamma, reuse=getattr(args, "reuse", None),
                    leaf=getattr(args, "leaf", None), preset=args.preset, sweep=_sweep_given(args))


def _print_sweep(res: dict) -> None:
    """``select-alpha``'s table: the chosen α, how it was scored, and every α's return."""
    tables, exact = res["score"] == "tables", res["score"] == "exact"
    how = (f"scored on the tables: {res['cells']} cells, {res['searches']} searches in "
           f"{res['rounds']} round{'s' if res['rounds'] > 1 else ''}" if tables
           else f"scored exactly on the tables: {res['cells']} cells, the policy known at every step" if exact
           else f"{res['rounds']} rounds")
    tie = "; a tie: every α within 1 s.e. of the best" if res["tie"] else ""
    print(f"chosen α = {res['alpha']}   ({res['wall_s']:.2f} s, {how}, "
          f"{res['iterations']} iterations per decision{tie})")
    kind, unit = ("expected", "searches a cell at most") if tables else ("mean", "episodes")
    for a, sc in res["scores"].items():
        if exact:
            print(f"  α = {float(a):<5} expected return {sc:8.4f}")
        else:
            print(f"  α = {float(a):<5} {kind} return {sc:8.4f} ± {res['stderr'][a]:.4f}  "
                  f"({res['episodes'][a]} {unit})")


def _report_sweep(result: dict) -> None:
    """The α-selection line on stderr (ties said)."""
    sweep = result.get("alpha_selection")
    if sweep is not None:
        tie = "; a tie: every α within 1 s.e. of the best" if sweep["tie"] else ""
        print(f"α-selection: α = {sweep['alpha']} in {sweep['wall_s']:.2f} s ({sweep['score']} score{tie})",
              file=sys.stderr)


def _print(result: dict, as_json: bool, skip: tuple[str, ...] = ()) -> None:
    if as_json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        if k not in skip:
            print(f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")


def _envs(as_json: bool) -> None:
    """Print every registered environment (what ``--env`` accepts) and what it offers."""
    from agent.envs import specs

    for spec in specs():
        row = {"env": spec.name, "summary": spec.summary, "set": list(spec.set_keys), "tabular": spec.tabular,
               "world": spec.world is not None, "daemon": spec.plannable_from_wire,
               "estimator": spec.estimator is not None, "stale_q_checkpoint": spec.stale_q.checkpoint}
        if as_json:
            print(json.dumps(row))
        else:
            kind = "tabular" if row["tabular"] else "model"
            daemon = "daemon" if row["daemon"] else "no daemon"
            print(f"{spec.name:<14} {kind:<8} {daemon:<10} --set {','.join(spec.set_keys):<40} {spec.summary}")


def _check_envs(names: list[str], as_json: bool) -> int:
    """``envs --check``: each named spec (none: every one) through ``check_spec``; 1 if one fails."""
    from agent.envs import check_spec, get, specs
    from agent.envs.check import SpecCheckError

    failed = 0
    for spec in [get(n) for n in names] or specs():
        try:
            check_spec(spec)
            problems = []
        except SpecCheckError as e:
            problems = e.problems
        failed += bool(problems)
        if as_json:
            print(json.dumps({"env": spec.name, "ok": not problems, "problems": problems}))
        else:
            print(f"{spec.name}: ok" if not problems else f"{spec.name}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    from agent.cli.config import parse_args

    args = parse_args(build_parser(), argv)
    if args.cmd == "train":
        if args.kind == "alphazero":
            from agent.experiments.train_alphazero import run_train as run_az
        else:
            from agent.experiments.train import run_train as run_az

        return run_az(args)
    if args.cmd == "health":
        return args.func(args)
    if args.cmd == "status":
        from agent.cli.status import run_status

        return run_status(args)
    if args.cmd in ("record", "replay", "report"):
        from agent.cli.record import run_record

        return run_record(args)
    if args.cmd == "dashboard":
        from agent.cli.dashboard import run_dashboard

        return run_dashboard(args)
    if args.cmd in ("simulator", "detector", "agent", "inject", "router", "watch"):
        from agent.cli.nodes import run_node

        return run_node(args)
    try:
        if args.cmd == "envs" and args.check is not None:
            return _check_envs(args.check, args.json)
        if args.cmd == "envs":
            _envs(args.json)
        elif args.cmd == "evaluate":
            from agent.experiments.evaluate import evaluate

            result = evaluate(_spec(args), workers=args.workers, backend=args.backend, address=args.address)
            _report_sweep(result)
            _print(result, args.json, skip=("returns", "alpha_selection"))
        elif args.cmd == "bench":
            from agent.experiments.bench import bench

            if args.decisions < 1:
                raise ParamError("decisions", f"{args.decisions!r} is outside the accepted range [1, inf)")
            from agent.experiments.evaluate import with_swept_alpha

            spec = _spec(args)
            spec.validate()
            spec, sweep = with_swept_alpha(spec)
            result = bench(spec, args.decisions)
            if sweep is not None:
                result["alpha_selection"] = sweep.to_dict()
                _report_sweep(result)
            _print(result, args.json, skip=("alpha_selection",))
        elif args.cmd == "bounds":
            from agent.experiments.bounds import bounds, format_bounds

            res = bounds(args.env, Overrides.parse(args.set).as_dict(), delta=args.delta)
            print(json.dumps(res) if args.json else format_bounds(res))
        elif args.cmd == "select-alpha":
            res = _sweep(args)
            if args.json:
                print(json.dumps(res))
            else:
                _print_sweep(res)
        elif args.cmd == "reproduce":
            from agent.experiments.reproduce import reproduce

            if args.workers is not None and args.workers < 1:
                raise ParamError("workers", f"{args.workers!r} is outside the accepted range [1, inf)")
            res = reproduce(args.out, quick=args.quick, only=args.only, workers=args.workers, backend=args.backend,
                            address=args.address, progress=not args.no_progress, seed=args.seed)
            if args.json:
                print(json.dumps(res))
            else:
                print(f"{res['cells']} cells, {res['run']} chunks run, {res['skipped']} resumed, "
                      f"{res['wall_s']:.0f} s; outputs in {res['out']}:")
                for f in res.get("files", []):
                    print(f"  {f}")
        elif args.cmd == "schema":
            from agent.cli.schema import registry_schemas
            from schemas import write_json_schemas

            for path in write_json_schemas(args.out, **registry_schemas()):
                print(path)
        elif args.cmd == "demo":
            if args.single_process:
                from agent.experiments.demo import demo

                demo(steps=args.steps, change_at=args.change_at, gravity=args.gravity, budget_ms=args.budget_ms,
                     seed=args.seed)
            else:
                from agent.cli.record import demo_record_kwargs
                from agent.nodes.demo import demo as zdemo

                zdemo(env=args.env, duration_s=args.duration, run=args.run, listen=args.listen,
                      topology=args.topology, period_ms=args.period_ms, budget_ms=args.budget_ms,
                      json_summary=args.json_summary, dashboard=args.dashboard,
                      dashboard_port=args.dashboard_port, drift=args.drift, rt_priority=args.rt_priority,
                      nsgym=args.nsgym, **demo_record_kwargs(args.record))
    except (ValueError, RuntimeError) as e:
        from agent.errors import is_user_error

        if not is_user_error(e):
            raise
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    return 0
