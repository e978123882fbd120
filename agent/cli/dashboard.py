"""``pamcts dashboard --run NAME``: a live web page of one run, read-only, served on 127.0.0.1 by default."""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def add_parser(sub: Any) -> None:
    from agent.cli.nodes import add_zenoh_args

    p = sub.add_parser("dashboard", help="a live web page of a run: decisions, α, Ḡ and Q, latencies, misses, "
                                         "params changes, returns per version, nodes alive")
    p.add_argument("--port", type=int, default=8080, help="HTTP port (default 8080; 0: a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="HTTP address (default 127.0.0.1; the page has no authentication)")
    p.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    add_zenoh_args(p)


def _check(args: argparse.Namespace) -> None:
    from agent.models import ParamError
    from agent.nodes.runtime import check_run

    check_run(args.run, "--run")
    if not 0 <= args.port <= 65535:
        raise ParamError("--port", f"{args.port}; accepted: 0 to 65535 (0: a free port)")
    if args.seconds is not None and not 0 < args.seconds <= 86400 * 365:
        raise ParamError("--seconds", f"{args.seconds!r}; accepted: a number of seconds in (0, 31536000]")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``pamcts dashboard``; returns the exit code."""
    from agent.cli.nodes import _serve
    from agent.errors import is_user_error
    from agent.nodes.dashboard import Feed
    from agent.nodes.dashboard_http import make_server
    from agent.nodes.runtime import open_session, zenoh_config

    try:
        _check(args)
        session = open_session(zenoh_config(args.mode, args.connect, args.listen, args.zenoh_config))
    except (ValueError, RuntimeError) as e:
        if not is_user_error(e):
            raise
        print(f"pamcts dashboard: error: {e}", file=sys.stderr)
        return 2
    feed = Feed(session, args.run)
    try:
        server = make_server(feed, args.host, args.port)
    except OSError as e:
        feed.close()
        session.close()
        print(f"pamcts dashboard: error: --host/--port: cannot listen on {args.host}:{args.port} ({e.strerror}); "
              "pick another --port (0: a free one)", file=sys.stderr)
        return 2
    host, port = server.server_address[:2]
    if args.host not in LOOPBACK:
        print(f"pamcts dashboard: warning: listening on {args.host}, reachable from other machines without "
              "authentication", file=sys.stderr)
    print(f"pamcts dashboard: http://{'[' + host + ']' if ':' in host else host}:{port}/ (run {args.run})",
          flush=True)
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True).start()

    class _Dashboard:
        def close(self) -> None:
            server.shutdown()
            server.server_close()
            feed.close()
            session.close()

    _serve(_Dashboard(), lambda stop: stop.wait(args.seconds))
    return 0
