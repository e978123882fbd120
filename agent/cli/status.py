"""``pamcts status --run NAME``: every node's status reply and liveliness, as a table or as JSON.

Asks the status queryables (``pamcts/<run>/<node>/status``, a :class:`~schemas.messages.NodeStatus`
each) and the liveliness tokens (``pamcts/<run>/alive/<node>``, declared by a node once it is ready)
of the simulator, the detector and the agent. Exit 0 when all three answer, 1 when some do not (the
message names them), 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from typing import Any

NODES = ("simulator", "detector", "agent")


def add_parser(sub: Any) -> None:
    from agent.cli.nodes import add_zenoh_args

    p = sub.add_parser("status", help="every node's status reply and liveliness for a run (table or --json)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.add_argument("--timeout", type=float, default=3.0, metavar="S",
                   help="wait up to S seconds for the nodes to answer (default 3)")
    add_zenoh_args(p)


def _alive(session: Any, run: str, timeout_s: float) -> set[str]:
    """The nodes of ``run`` whose liveliness token is visible."""
    try:
        replies = list(session.liveliness().get(f"pamcts/{run}/alive/*", timeout=timeout_s))
    except Exception:  # a failed query: nobody is seen alive
        return set()
    return {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}


def _statuses(session: Any, run: str, timeout_s: float) -> dict[str, Any]:
    """node -> its NodeStatus, asking all three at once until each answered or ``timeout_s`` passed."""
    from schemas import keys
    from schemas.messages import NodeStatus
    from schemas.wire import WireError, decode

    found: dict[str, Any] = {}
    end = time.monotonic() + timeout_s
    while True:
        left = end - time.monotonic()
        try:
            replies = list(session.get(keys.status(run, "*"), timeout=max(0.1, min(1.0, left))))
        except Exception:
            replies = []
        for r in replies:
            if r.ok is None:
                continue
            try:
                st = decode(NodeStatus, r.ok.payload.to_bytes())
            except WireError:
                continue
            if st.run == run:
                found[st.node] = st
        if len(found) == len(NODES) or time.monotonic() >= end:
            return found
        time.sleep(0.1)


def collect(session: Any, run: str, timeout_s: float) -> dict[str, Any]:
    """The status report of ``run``: ``{"run", "nodes": {node: {"alive", "status"}}, "missing", "ok"}``."""
    statuses = _statuses(session, run, timeout_s)
    alive = _alive(session, run, max(0.2, min(1.0, timeout_s)))
    nodes = {n: {"alive": n in alive, "status": statuses[n].model_dump(mode="json") if n in statuses else None}
             for n in NODES}
    missing = [n for n in NODES if n not in statuses or n not in alive]
    return {"run": run, "nodes": nodes, "missing": missing, "ok": not missing}


def format_table(report: dict[str, Any]) -> str:
    head = f"{'node':<10} {'alive':<5} {'status':<7} {'recv':>7} {'rejected':>8} {'decisions':>9} {'misses':>6} " \
           f"{'ver':>5} {'α':>5}  params"
    lines = [f"run {report['run']}", head]
    for n, row in report["nodes"].items():
        st = row["status"]
        if st is None:
            lines.append(f"{n:<10} {'yes' if row['alive'] else 'no':<5} {'none':<7}")
            continue
        alpha = "-" if st.get("alpha") is None else f"{st['alpha']:g}"
        lines.append(f"{n:<10} {'yes' if row['alive'] else 'no':<5} {'ok':<7} {st['received']:>7} "
                     f"{sum(st['rejected'].values()):>8} {st['decisions']:>9} {st['deadline_misses']:>6} "
                     f"{st['params_version']:>5} {alpha:>5}  {json.dumps(st.get('params'))}")
        if st.get("decision_ms_p50") is not None:
            lines.append(f"{'':<10} decision ms p50 {st['decision_ms_p50']:.2f}, p99 {st['decision_ms_p99']:.2f} "
                         "(last 1,000 decisions)")
        if st["rejected"]:
            lines.append(f"{'':<10} rejected: {', '.join(f'{k} {v}' for k, v in sorted(st['rejected'].items()))}")
        for version, r in (st.get("returns_by_version") or {}).items():
            mean = "-" if r["mean_return"] is None else f"{r['mean_return']:.3f}"
            se = "" if r["stderr"] is None else f" ± {r['stderr']:.3f}"
            alpha = "-" if r.get("alpha") is None else f"{r['alpha']:g}"
            lines.append(f"{'':<10} v{version}: {r['episodes']} episodes, mean return {mean}{se}, α {alpha}, "
                         f"{r.get('mean_iterations') or 0:.0f} iterations a decision")
    if report["missing"]:
        lines.append("missing: " + ", ".join(
            f"{n} ({'no status reply' if report['nodes'][n]['status'] is None else 'no liveliness token'})"
            for n in report["missing"]))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``pamcts status``; returns the exit code."""
    from agent.errors import is_user_error
    from agent.nodes.runtime import open_session, zenoh_config

    if not args.timeout > 0 or args.timeout > 600:
        print(f"pamcts status: error: timeout: {args.timeout!r} is outside the accepted range (0, 600] seconds",
              file=sys.stderr)
        return 2
    if not re.fullmatch(r"[A-Za-z0-9_\-]{1,64}", args.run):
        print(f"pamcts status: error: run: {args.run!r}; accepted: 1 to 64 letters, digits, '-' and '_'",
              file=sys.stderr)
        return 2
    try:
        session = open_session(zenoh_config(args.mode, args.connect, args.listen, args.zenoh_config))
    except (ValueError, RuntimeError) as e:
        if not is_user_error(e):
            raise
        print(f"pamcts status: error: {e}", file=sys.stderr)
        return 2
    try:
        report = collect(session, args.run, args.timeout)
    finally:
        session.close()
    print(json.dumps(report) if args.json else format_table(report), flush=True)
    if report["missing"]:
        print(f"pamcts status: {', '.join(report['missing'])} not answering for run {args.run!r}", file=sys.stderr)
        return 1
    return 0
