"""``pamcts simulator|detector|agent|inject``: thin process wrappers around the node classes.

Each opens one Zenoh session (flags, then ``ZENOH_*`` variables), runs the node loop until SIGINT /
SIGTERM (or its episode count), closes the session and exits 0. Start-up errors exit 2 with a
message.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from typing import Any

from agent.alpha import SCORES
from agent.cli.common import set_keys_help
from agent.envs import PRESETS
from agent.envs import names as env_names
from agent.models import ParamError
from agent.models.base import Overrides

log = logging.getLogger("pamcts")


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--run", required=True, help="run name: the key prefix pamcts/<run>/…")
    p.add_argument("--connect", action="append", default=None, metavar="EP", help="endpoint to connect to (repeat)")
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="EP",
        help="endpoint to listen on (default tcp/127.0.0.1:0; other interfaces only when given)",
    )
    p.add_argument("--mode", choices=("peer", "client"), help="Zenoh mode (default peer, or ZENOH_MODE)")
    p.add_argument("--zenoh-config", help="Zenoh JSON5 config file (or ZENOH_CONFIG), e.g. TLS / user-password")
    add_log_args(p)
    p.add_argument("--config", metavar="TOML",
                   help="run config file (or PAMCTS_CONFIG): run, env, set, budget, period, sweep, zenoh, seed…; "
                        "flags override it (see examples/run.toml)")


def add_log_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("-v", "--verbose", action="store_true", help="debug logs (default: lifecycle at INFO)")
    g.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")


def log_level(args: argparse.Namespace) -> int:
    """DEBUG with -v, WARNING with -q, else INFO (a node's lifecycle: start, ready, changes, α)."""
    if getattr(args, "verbose", False):
        return logging.DEBUG
    return logging.WARNING if getattr(args, "quiet", False) else logging.INFO


def add_rt_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rt-priority", type=int, metavar="N",
                   help="run under SCHED_FIFO at priority N (1-99; needs root or CAP_SYS_NICE): no ordinary "
                        "process can delay this node")


def _node_parser(sub: Any, name: str, help: str, set_help: str) -> argparse.ArgumentParser:
    """A node command's parser with what every node takes: --env, --set, --seed, Zenoh and RT options."""
    p = sub.add_parser(name, help=help)
    p.add_argument("--env", required=True, choices=env_names())
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_keys_help(set_help))
    p.add_argument("--seed", type=int, default=0)
    add_zenoh_args(p)
    add_rt_arg(p)
    return p


def add_parser(sub: Any) -> None:
    as_given = "the problem the world starts as (e.g. map=4x4), as given to the simulator"
    si = _node_parser(sub, "simulator", "the world node", "the problem the world starts as (e.g. map=4x4)")
    si.add_argument("--sim-mode", choices=("realtime", "lockstep"), default="realtime")
    si.add_argument("--period-ms", type=float, default=50.0)
    si.add_argument("--agent-budget-ms", type=float, help="refuse to start when this is not below the period")
    si.add_argument("--episodes", type=int, help="stop after this many episodes")
    si.add_argument("--wait-for-agent", type=float, default=60.0, metavar="S",
                    help="wait up to S seconds for an agent's liveliness token before the first tick, so no step "
                         "is missed before an agent exists (default 60; 0: tick at once)")
    si.add_argument("--drift", action="append", default=[], metavar="KEY=RATE[@N]",
                    help="a drifting world: add RATE to KEY every N steps (default 1), or KEY=walk:SD[@N] for a "
                         "random walk; repeatable (e.g. masspole=0.1 --drift gravity=walk:1@3)")
    si.add_argument("--drift-persist", action="store_true",
                    help="the drift goes on across episodes (default: each episode starts from the start params)")
    si.add_argument("--nsgym", metavar="SCENARIO",
                    help="run NS-Gym's own env as the world (the nsgym extra): lake, lake-slow, lake-fast "
                         "(frozenlake), cart, cart-fast (cartpole) or cliff (gymcliff); its schedulers move the "
                         "parameters")
    si.add_argument("--nsgym-level", choices=("full", "flag", "none"), default="full",
                    help="the NS-Gym env's notification level (default full)")
    si.add_argument("--state-dir", metavar="DIR",
                    help="keep the params in force, their version and the last change taken in DIR, and resume "
                         "from them on a restart (a change an operator injected is not lost)")
    si.add_argument("--max-steps", type=int, metavar="N",
                    help="the episode's step limit (default: the env's); every state carries it, and the agent "
                         "plans for the steps left")

    de = _node_parser(sub, "detector", "the change-detector node", as_given)
    de.add_argument(
        "--detect",
        dest="detect_mode",
        choices=("noise", "estimate", "drift"),
        default="noise",
        help="noise: true + N(0, σ); estimate: fitted from observed transitions; drift: parameters that "
             "drift, tracked after every transition",
    )
    de.add_argument("--drift-half-life", type=float, metavar="STEPS",
                    help="drift: steps after which a transition weighs half (default: the estimator's)")
    de.add_argument("--drift-episodes", choices=("restart", "pool", "continue"), default="restart",
                    help="drift: at a new episode start again from the start params (restart, as the simulator's "
                         "drift does), keep one estimate by episode step (pool: a schedule that restarts with "
                         "every episode) or go on (continue: with the simulator's --drift-persist)")
    de.add_argument("--sigma", action="append", default=[], metavar="KEY=S", help="noise σ per parameter")

    ag = _node_parser(sub, "agent", "the PA-MCTS decision daemon", as_given)
    ag.add_argument("--budget-ms", type=float, default=20.0)
    ag.add_argument("--period-ms", type=float, help="the simulator's period; the budget must be below it")
    ag.add_argument("--iteration-cap", type=int, metavar="N",
                    help="a decision also stops after N search iterations (default: the preset's, 300 on cartpole; "
                         "0: only the budget stops it)")
    ag.add_argument("--alpha", help="a number: the starting α, swept again on changes; auto: swept on every "
                                    "change (1, the stale policy alone, on the params its Q was learned on); "
                                    "default: the env's preset's α on every change, no sweep (0 on tabular envs), "
                                    "else auto")
    ag.add_argument("--preset", choices=PRESETS, default="best",
                    help="best (default): the env's best measured search and sweep score; paper: UCT with averaged "
                         "rollout returns, α scored by simulated episodes")
    ag.add_argument("--no-sweep", action="store_true", help="keep α fixed on changes")
    ag.add_argument("--sweep-racing", type=float, metavar="Z",
                    help="prune the α sweep by racing (drop α more than Z paired standard errors below the "
                         "leader) instead of successive halving")
    ag.add_argument("--sweep-score", choices=SCORES,
                    help="how the α sweep scores α: simulated episodes (the paper's design), margin (rewards weighted "
                         "by the distance from failure: cartpole), tables (frozenlake, cliffwalking: exact evaluation "
                         "on the model's tables) or auto (default: from the preset)")
    ag.add_argument("--checkpoint", help="stale DDQN checkpoint (default: the shipped one for the env)")
    ag.add_argument("--state-dir", metavar="DIR",
                    help="keep the α chosen per params in DIR: a restarted agent does not sweep again for params it "
                         "has an α for")
    ag.add_argument("--resweep-s", type=float, default=0.0, metavar="S",
                    help="drift: sweep α again at most every S seconds (default 0)")
    ag.add_argument("--resweep-move", type=float, default=0.0, metavar="D",
                    help="drift: sweep α again only once the params moved D from the last sweep's (largest "
                         "change of a number, relative above 1; default 0)")

    ro = sub.add_parser("router", help="a router-mode Zenoh session (there is no zenohd on PyPI)")
    ro.add_argument("--listen", action="append", default=None, metavar="EP",
                    help="endpoint to listen on (repeat; overrides the config file's)")
    ro.add_argument("--zenoh-config", help="Zenoh JSON5 config file, e.g. DIR/router.json5 of pamcts certs "
                                           "(TLS and access control)")
    add_log_args(ro)

    wa = sub.add_parser("watch", help="print decisions, estimates and α events of a run as a live table")
    wa.add_argument("--every", type=int, default=20, help="print every N-th decision (default 20)")
    wa.add_argument("--seconds", type=float, help="stop after S seconds, 0 < S <= 31536000 (default: until Ctrl-C)")
    add_zenoh_args(wa)

    inj = sub.add_parser("inject", help="inject a parameter change into a running simulator")
    inj.add_argument("--env", required=True, choices=env_names())
    inj.add_argument("--set", action="append", required=True, metavar="KEY=VALUE",
                     help=set_keys_help("the changed parameters"))
    inj.add_argument("--seq", type=int, help="sequence number (default: the current time in ms)")
    add_zenoh_args(inj)


def _session(args: argparse.Namespace) -> Any:
    """The command's Zenoh session; in peer mode, a warning for each endpoint to connect to where nothing listens
    (Zenoh retries it without a word, so a mistyped port would otherwise look like a quiet run)."""
    from agent.nodes.runtime import open_session, peer_endpoints, unreachable, zenoh_config

    session = open_session(zenoh_config(args.mode, args.connect, args.listen, args.zenoh_config))
    for ep in unreachable(peer_endpoints(args.mode, args.connect)):
        log.warning("%s: nothing listens at %s yet (peer mode: Zenoh keeps trying to connect; is the node or router "
                    "there up, and is the port right?)", args.cmd, ep)
    return session


def _serve(node: Any, loop: Any) -> Any:
    """Run ``loop(stop)`` until it returns or a SIGINT / SIGTERM arrives; always close the node."""
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return loop(stop)
    finally:
        node.close()
        for s, h in old.items():
            signal.signal(s, h)


def run(args: argparse.Namespace) -> int:
    """Entry point of the node sub-commands; returns the exit code."""

    logging.basicConfig(
        level=log_level(args),
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        _check_args(args)
        if args.cmd == "inject":
            return _inject(args)
        if args.cmd == "router":
            return _router(args)
        if args.cmd == "watch":
            return _watch(args)
        if getattr(args, "rt_priority", None) is not None:
            from agent.nodes.realtime import realtime_priority

            log.info("%s: %s", args.cmd, realtime_priority(args.rt_priority))  # before Zenoh starts its threads
        log.info("%s: starting (run %s, env %s%s)", args.cmd, args.run, args.env,
                 "".join(f", {k}={v}" for k, v in Overrides.parse(args.set).items))
        session = _session(args)
        try:
            node = _make_node(args, session)
        except BaseException:
            session.close()
            raise
        result = _serve(node, node.serve)  # (the node froze its start-up objects out of the GC when ready)
        if result is not None:
            print(json.dumps({"node": args.cmd, **result}), flush=True)
        return 0
    except (ValueError, RuntimeError) as e:
        from agent.errors import is_user_error

        if not is_user_error(e):
            raise
        print(f"pamcts {args.cmd}: error: {e}", file=sys.stderr)
        return 2


def _check_args(args: argparse.Namespace) -> None:
    """The checks every node and command shares, before any Zenoh session (one line and exit 2 each)."""
    if getattr(args, "run", None) is not None:
        from agent.nodes.runtime import check_run

        check_run(args.run, "--run")
    if args.cmd == "watch" and args.every < 1:
        raise ParamError("--every", f"{args.every}; accepted: an integer >= 1 (print every N-th decision)")
    if args.cmd == "watch" and args.seconds is not None and not 0 < args.seconds <= 86400 * 365:
        raise ParamError("--seconds", f"{args.seconds!r}; accepted: a number of seconds in (0, 31536000]")
    if args.cmd == "simulator" and not 0 <= args.wait_for_agent <= 86400:
        raise ParamError("--wait-for-agent", f"{args.wait_for_agent!r}; accepted: a number of seconds in [0, 86400]")


def _one_line(e: Exception) -> ParamError:
    """A pydantic ValidationError (or any error) as one ParamError naming the field, without pydantic's URL."""
    errors = getattr(e, "errors", None)
    if not callable(errors):
        return e if isinstance(e, ParamError) else ParamError("value", str(e) or repr(e))
    first = errors()[0]
    msg = str(first.get("msg", "")).removeprefix("Value error, ")
    field, sep, rest = msg.partition(": ")
    if sep and " " not in field:  # our validators' messages already start with the field (set.p: …)
        return ParamError(field, rest)
    loc = ".".join(str(x) for x in first.get("loc", ())) or "value"
    return ParamError(loc, f"{first.get('input')!r}: {msg}")


def _make_node(args: argparse.Namespace, session: Any) -> Any:
    sets = Overrides.parse(getattr(args, "set", [])).as_dict()
    if args.cmd == "simulator":
        from agent.nodes.runtime import StartupError
        from simulator_node.node import SimulatorNode

        if args.agent_budget_ms is not None and args.agent_budget_ms >= args.period_ms:
            raise StartupError(f"agent budget {args.agent_budget_ms} ms must be below the period {args.period_ms} ms")
        return SimulatorNode(
            args.env,
            args.run,
            session,
            mode=args.sim_mode,
            period_ms=args.period_ms,
            episodes=args.episodes,
            seed=args.seed,
            sets=sets,
            wait_for_agent_s=args.wait_for_agent,
            drift=args.drift,
            drift_persist=args.drift_persist,
            nsgym=args.nsgym,
            nsgym_level=args.nsgym_level,
            max_steps=args.max_steps,
            state_dir=args.state_dir,
        )
    if args.cmd == "detector":
        from change_detector.node import DetectorNode

        sigma = {}
        for k, v in Overrides.parse(args.sigma).items:
            try:
                sigma[k] = float(v)
            except ValueError:
                raise ParamError(f"sigma.{k}", f"expected a number, got {v!r}") from None
        drift = {} if args.drift_half_life is None else {"half_life": args.drift_half_life}
        return DetectorNode(args.env, args.run, session, mode=args.detect_mode, sigma=sigma, seed=args.seed,
                            sets=sets, drift=drift, drift_episodes=args.drift_episodes)
    from agent.nodes.daemon import AgentDaemon
    from agent.online import ResweepRule

    return AgentDaemon(
        args.env,
        args.run,
        session,
        budget_ms=args.budget_ms,
        period_ms=args.period_ms,
        alpha=_daemon_alpha(args),
        sweep=None if args.no_sweep else {"racing": args.sweep_racing, "score": args.sweep_score},
        resweep=ResweepRule(move=args.resweep_move, seconds=args.resweep_s),
        seed=args.seed,
        checkpoint=args.checkpoint,
        sets=sets,
        preset=args.preset,
        iteration_cap=args.iteration_cap,
        state_dir=args.state_dir,
    )


def _daemon_alpha(args: argparse.Namespace) -> float | str | None:
    """The agent's ``--alpha``: a number, ``"auto"``, or None (the preset's); a sweep option given
    (``--sweep-racing``, ``--sweep-score``) asks for the sweep, as ``evaluate``'s sweep options do."""
    from agent.cli.common import alpha_arg

    alpha = alpha_arg(None if args.alpha is None else str(args.alpha))
    if alpha is None and (args.sweep_racing is not None or args.sweep_score is not None):
        return "auto"
    return alpha


def _inject(args: argparse.Namespace) -> int:
    """Send a ChangeCommand once the simulator is reachable, then confirm it was applied."""
    from agent.nodes.runtime import StartupError, query_status
    from schemas import keys
    from schemas.messages import ChangeCommand
    from schemas.wire import encode

    sets = Overrides.parse(args.set).as_dict()
    try:
        cmd = ChangeCommand(run=args.run, env=args.env, set=sets, seq=args.seq or int(time.time() * 1000))
    except Exception as e:  # a pydantic ValidationError: its first error names the key
        raise _one_line(e) from None
    session = _session(args)

    def outcome(st: Any) -> Any:
        lc = getattr(st, "last_change", None)
        return lc if lc is not None and lc.seq == cmd.seq else None

    try:
        before = query_status(session, args.run, "simulator", 5.0)
        if before is None:
            raise StartupError(f"no simulator answers for run {args.run!r}")
        session.put(keys.change(args.run), encode(cmd), encoding="application/msgpack")
        after, end = before, time.monotonic() + 5.0
        # the simulator reports the change's outcome (applied, or refused with the reason) in its status reply;
        # one without that field is followed by its params version only
        while (after is not None and outcome(after) is None and after.params_version <= before.params_version
               and time.monotonic() < end):
            time.sleep(0.05)
            after = query_status(session, args.run, "simulator", 1.0)
    finally:
        session.close()
    done = outcome(after)
    applied = done.applied if done is not None else (after is not None and after.params_version > before.params_version)
    if not applied:
        if done is not None and done.reason:
            print(f"pamcts inject: error: the simulator refused change {cmd.seq}: {done.reason}", file=sys.stderr)
            return 2
        if after is None:
            reason = "the simulator stopped answering"
        else:
            new = {k: n - before.rejected.get(k, 0) for k, n in after.rejected.items() if n > before.rejected.get(k, 0)}
            reason = (f"no outcome within 5 s (messages it rejected meanwhile: {new or 'none'}; on a wire with "
                      f"access control only the operator's identity may put {keys.change(args.run)})")
        print(f"pamcts inject: error: change {cmd.seq} was not applied: {reason}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "injected": cmd.model_dump(mode="json"),
                "applied": applied,
                "params": after.params if after else None,
                "params_version": after.params_version if after else None,
            }
        )
    )
    return 0


def _router(args: argparse.Namespace) -> int:
    """Route between client-mode sessions until SIGINT / SIGTERM."""
    from agent.nodes.runtime import StartupError, open_session, zenoh_config

    if not args.listen and not args.zenoh_config:
        raise StartupError("router: give --listen EP or --zenoh-config FILE")
    session = open_session(zenoh_config("router", None, args.listen, args.zenoh_config, env={}))

    class _Node:
        def close(self) -> None:
            session.close()

    print(json.dumps({"router": args.listen}), flush=True)
    _serve(_Node(), lambda stop: stop.wait())
    return 0


def _watch(args: argparse.Namespace) -> int:
    """Subscribe to a run's decisions, estimates, true params and α events; print them as they come."""
    from agent.nodes.episodes import EpisodeTally, LatencyWindow
    from schemas import keys
    from schemas.messages import AlphaSelected, Decision, ParamEstimate, State, TrueParams
    from schemas.wire import WireError, decode

    session = _session(args)
    count = [0]
    lock = threading.Lock()
    # The "met" column is the simulator's verdict: the state after step k says whether the decision for k was
    # applied or came too late (State.late: the fallback was applied). A row waits for that state (one period).
    rows: dict[tuple[int, int], Any] = {}  # (episode, step) -> a decision to print, waiting for its verdict
    verdicts: dict[tuple[int, int], bool] = {}  # (episode, step) -> late, for a decision not seen yet
    tally = EpisodeTally()  # episode returns per params version, printed as each episode ends
    latency = LatencyWindow()  # the decisions' own decision_ms

    def sub(key: str, cls: Any, show: Any) -> None:
        def cb(sample: Any) -> None:
            try:
                show(decode(cls, sample.payload.to_bytes()))
            except WireError as e:
                print(f"(rejected {key}: {e.reason})", flush=True)
        session.declare_subscriber(key, cb)

    def row(d: Any, late: bool | None) -> None:
        g = " ".join("   -  " if x is None else f"{x:6.2f}" for x in d.g_values)
        met = "?" if late is None else "LATE" if late else "yes"
        print(f"{d.episode:>4} {d.step:>6} {d.action:>3} {d.alpha:>5.2f} {d.iterations:>7} {d.decision_ms:>7.2f} "
              f"{met:>4} v{d.params_version:<3} {g}", flush=True)

    def decision(d: Any) -> None:
        with lock:
            tally.decided(d.alpha, d.iterations)
            latency.add(d.decision_ms)
            count[0] += 1
            if (count[0] - 1) % args.every:
                return
            late = verdicts.pop((d.episode, d.step), None)
            if late is None:
                rows[(d.episode, d.step)] = d
                while len(rows) > 1000:
                    rows.pop(next(iter(rows)))
                return
        row(d, late)

    def state(s: Any) -> None:
        with lock:
            ended = tally.observe(s)
            if ended is not None:
                print(f"* episode {s.episode} ended at step {s.step}: return {ended[1]:g}; {tally.line(ended[0])}; "
                      f"{latency.line()}", flush=True)
        if s.action is None or s.step == 0:
            return  # a reset: no decision led here
        key = (s.episode, s.step - 1)
        with lock:
            d = rows.pop(key, None)
            if d is None:
                verdicts[key] = s.late  # the decision may come after its verdict (it was late)
                while len(verdicts) > 1000:
                    verdicts.pop(next(iter(verdicts)))
                return
        row(d, s.late)

    print(f"{'ep':>4} {'step':>6} {'act':>3} {'α':>5} {'iters':>7} {'ms':>7} {'met':>4} {'ver':<4} Ḡ per action")
    sub(keys.decision(args.run), Decision, decision)
    sub(keys.state(args.run), State, state)
    sub(keys.true_params(args.run), TrueParams, lambda m: print(f"* true params v{m.version}: {m.params}", flush=True))
    sub(keys.estimate(args.run), ParamEstimate,
        lambda m: print(f"* estimate #{m.seq} ({m.source}"
                        f"{'' if m.true_version is None else f', for true params v{m.true_version}'}): {m.params}",
                        flush=True))
    sub(keys.alpha(args.run), AlphaSelected, lambda m: print(
        f"* α = {m.alpha} for v{m.params_version} (sweep {m.sweep_ms:.0f} ms)", flush=True))

    class _Node:
        def close(self) -> None:
            session.close()

    _serve(_Node(), lambda stop: stop.wait(args.seconds))
    for d in rows.values():  # no verdict came (the simulator stopped, or the run ended)
        row(d, None)
    for version, t in tally.summary().items():
        if t["episodes"]:
            print(f"returns {tally.line(int(version))}; α {t.get('alpha')}, "
                  f"{t.get('mean_iterations') or 0:.0f} iterations a decision", flush=True)
    print(f"{count[0]} decisions; {latency.line()}", flush=True)
    return 0
