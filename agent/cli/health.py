"""``pamcts health``: exit 0 when one node of a run is up, 1 when not (a Docker / compose healthcheck).

* ``--node simulator|detector|agent``: the node answers its status queryable
  (``pamcts/<run>/<node>/status``) and holds its liveliness token (``pamcts/<run>/alive/<node>``),
  which it declares only once it can do its job (models loaded, warmed up).
* ``--node router``: a client-mode session to the router's endpoint opens (``--connect``, else
  ``ZENOH_CONNECT``).

It prints one JSON line: ``{"node", "run", "healthy", "alive", "status"}``. Zenoh settings come from the
flags, then the ``ZENOH_*`` variables, as for the nodes; an endpoint that cannot be reached is exit 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

NODES = ("router", "simulator", "detector", "agent")


def add_parser(sub: Any) -> None:
    """The ``health`` command."""
    p = sub.add_parser("health", help="exit 0 when a node of a run is up (status answered, liveliness held)")
    p.add_argument("--node", required=True, choices=NODES)
    p.add_argument("--run", help="run name (not needed for --node router)")
    p.add_argument("--timeout", type=float, default=3.0, metavar="S", help="wait up to S seconds (default 3)")
    p.add_argument("--connect", action="append", default=None, metavar="EP", help="endpoint to connect to (repeat)")
    p.add_argument("--mode", choices=("peer", "client"), help="Zenoh mode (default peer, or ZENOH_MODE)")
    p.add_argument("--zenoh-config", help="Zenoh JSON5 config file (or ZENOH_CONFIG)")


def _alive(session: Any, key: str, timeout_s: float) -> bool:
    try:
        return any(r.ok is not None for r in session.liveliness().get(key, timeout=timeout_s))
    except Exception:  # noqa: BLE001 - a failed query is "not alive"
        return False


def run(args: argparse.Namespace) -> int:
    from agent.nodes.runtime import StartupError, open_session, query_status, zenoh_config
    from schemas import keys

    if args.node != "router" and not args.run:
        print(f"pamcts health: error: --run is required for --node {args.node}", file=sys.stderr)
        return 2
    mode = "client" if args.node == "router" else args.mode
    out: dict[str, Any] = {"node": args.node, "run": args.run, "healthy": False, "alive": False, "status": None}
    try:
        session = open_session(zenoh_config(mode, args.connect, None, args.zenoh_config))
    except StartupError as e:
        out["error"] = str(e)
        print(json.dumps(out), flush=True)
        return 1
    try:
        if args.node == "router":
            out["alive"] = out["healthy"] = True  # the client session reached it
        else:
            status = query_status(session, args.run, args.node, args.timeout)
            out["status"] = None if status is None else status.model_dump(mode="json")
            out["alive"] = _alive(session, keys.alive(args.run, args.node), max(0.5, args.timeout / 2))
            out["healthy"] = status is not None and out["alive"]
    finally:
        session.close()
    print(json.dumps(out), flush=True)
    return 0 if out["healthy"] else 1
