"""``pamcts certs --out DIR``: a CA, a certificate and key per role, and one Zenoh config per role
(``DIR/<role>.json5``: mutual TLS, and the router's access control), for a wire that lets in only who belongs
(:mod:`agent.nodes.security`, docs/security.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``certs`` command."""
    p = sub.add_parser("certs", help="write a CA, per-role certificates and per-role Zenoh configs (mutual TLS, ACL)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write into (created)")
    p.add_argument("--host", action="append", default=None, metavar="NAME",
                   help="a DNS name or IP address clients reach the router at (repeat; default localhost, "
                        "127.0.0.1 and router, the compose service)")
    p.add_argument("--router", default="tls/localhost:7447", metavar="EP",
                   help="the router endpoint the clients' configs connect to (default tls/localhost:7447)")
    p.add_argument("--listen", default="tls/0.0.0.0:7447", metavar="EP",
                   help="the endpoint the router's config listens on (default tls/0.0.0.0:7447)")
    p.add_argument("--days", type=int, default=825, help="validity of the certificates in days, 1..36500 (default 825)")
    p.add_argument("--keep", action="store_true", help="leave a folder that already holds a CA as it is (exit 0)")


def run(args: argparse.Namespace) -> int:
    from agent.nodes.security import write_certs

    hosts = args.host or ["localhost", "127.0.0.1", "router"]
    print(json.dumps(write_certs(Path(args.out), hosts, args.router, args.listen, args.days, args.keep)), flush=True)
    return 0
