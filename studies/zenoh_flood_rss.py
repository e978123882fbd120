"""Is the one-time RSS step under a flood of oversized messages Zenoh's own? A bare Zenoh subscriber (a child
process with no pamcts code) under the flood of ``benchmarks/garbage_rss.py``: 6 rounds of 20 messages of 10 MB
on two keys, RSS read before and after each round (after 3 s).

    .venv/bin/python studies/zenoh_flood_rss.py                     # Zenoh's default limits
    .venv/bin/python studies/zenoh_flood_rss.py --max-message 1048576  # transport/link/rx/max_message_size

Prints one JSON line: the subscriber's RSS per round (MB), its growth, and the messages it received.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import psutil
import zenoh

from agent.nodes.harness import free_port


def subscriber(ep: str, max_message: int | None) -> None:
    """The child: listen on ``ep``, count what arrives on ``t/**``, print the count every second."""
    cfg: dict = {"mode": "peer", "listen": {"endpoints": [ep]}, "scouting": {"multicast": {"enabled": False}}}
    if max_message is not None:
        cfg["transport"] = {"link": {"rx": {"max_message_size": max_message}}}
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
    got = [0]
    session.declare_subscriber("t/**", lambda s: got.__setitem__(0, got[0] + (len(s.payload) > 0)))
    while True:
        time.sleep(1)
        print(got[0], flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-message", type=int, default=None, help="the subscriber's max_message_size (bytes)")
    ap.add_argument("--child", metavar="EP", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        subscriber(args.child, args.max_message)
        return 0
    ep = f"tcp/127.0.0.1:{free_port()}"
    extra = [] if args.max_message is None else ["--max-message", str(args.max_message)]
    child = subprocess.Popen([sys.executable, __file__, "--child", ep, *extra], stdout=subprocess.PIPE, text=True)
    try:
        time.sleep(2)
        pub = zenoh.open(zenoh.Config.from_json5(json.dumps(
            {"mode": "peer", "connect": {"endpoints": [ep]}, "scouting": {"multicast": {"enabled": False}}})))
        time.sleep(1)
        proc = psutil.Process(child.pid)
        rss = [round(proc.memory_info().rss / 2**20, 1)]
        junk = os.urandom(10 * 2**20)
        for _ in range(6):
            for i in range(20):
                pub.put("t/a" if i % 2 == 0 else "t/b", junk)
            time.sleep(3)
            rss.append(round(proc.memory_info().rss / 2**20, 1))
        pub.close()
    finally:
        child.kill()
    received = [int(line) for line in child.stdout.read().split() if line.isdigit()]
    from importlib.metadata import version

    print(json.dumps({"zenoh": version("eclipse-zenoh"),
                      "max_message_size": args.max_message, "rss_mb": rss, "growth_mb": round(rss[-1] - rss[0], 1),
                      "received": received[-1] if received else 0, "sent": 120}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
