"""The cost of the secured wire: state → decision latency through a router over plain TCP and over mutual TLS
with access control (``pamcts certs``), side by side.

Each round starts a router and the three nodes as its clients (FrozenLake, a real-time simulator ticking every
``--period-ms``, the agent deciding within ``--budget-ms``), once with ``tcp/`` endpoints and once with the
roles' configs of ``pamcts certs`` (TLS only, the ACL on); a viewer session measures each decision's latency
from its state's ``wall_time`` (stamped by the simulator when it publishes) to the decision's arrival, on the
same clock. Rounds alternate the two wires so that load on the machine falls on both.

    .venv/bin/python benchmarks/tls_latency.py --out results          # 3 rounds of 30 s per wire

Writes ``OUT/tls_latency.json``: per wire, the decisions measured and the latency p50 / p99 / max, and the ratio
of TLS's p99 to TCP's.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from loadkit import Watcher

from agent.nodes.harness import free_port, spawn_cli, stop_children, wait_for_port
from agent.nodes.runtime import open_session, zenoh_config
from agent.nodes.security import write_certs

NODES = ("simulator", "detector", "agent")


def one_round(wire: str, certs: Path, seconds: float, period_ms: int, budget_ms: int) -> list[float]:
    """One run of ``seconds`` of decisions on ``wire`` (``tcp`` or ``tls``): their state → decision ms."""
    port, run = free_port(), f"wire-{wire}"
    if wire == "tls":
        ep = f"tls/localhost:{port}"
        net = {role: ["--zenoh-config", str(certs / f"{role}.json5"), "--connect", ep] for role in (*NODES, "viewer")}
        router = ["router", "--zenoh-config", str(certs / "router.json5"), "--listen", f"tls/127.0.0.1:{port}"]
    else:
        ep = f"tcp/127.0.0.1:{port}"
        net = {role: ["--mode", "client", "--connect", ep] for role in (*NODES, "viewer")}
        router = ["router", "--listen", ep]
    extra = {"simulator": ["--sim-mode", "realtime", "--period-ms", str(period_ms)],
             "detector": ["--sigma", "p=0.0"], "agent": ["--budget-ms", str(budget_ms), "--period-ms", str(period_ms)]}
    procs = [spawn_cli(router)]
    try:
        wait_for_port(f"tcp/127.0.0.1:{port}")
        procs += [spawn_cli([node, "--env", "frozenlake", "--run", run, *net[node], *extra[node]]) for node in NODES]
        return _watch(wire, net["viewer"], run, seconds)
    finally:
        stop_children(procs)


def _watch(wire: str, net: list[str], run: str, seconds: float) -> list[float]:
    """The viewer (:class:`loadkit.Watcher`): latencies of the decisions that arrive within ``seconds`` of the
    first one."""
    config = net[1] if wire == "tls" else None
    session = open_session(zenoh_config(None if config else "client", [net[-1]], None, config, env={}))
    try:
        w = Watcher(session, run, "frozenlake")
        w.subscribe(("state", "decision"))
        end = time.monotonic() + 120
        while not w.decisions and time.monotonic() < end:
            time.sleep(0.1)
        if not w.decisions:
            raise RuntimeError(f"{wire}: no decision within 120 s")
        time.sleep(seconds)
        with w.lock:
            return [d[5] for d in w.decisions if d[5] == d[5]]  # e2e ms (NaN: its state not seen)
    finally:
        session.close()


def summary(ms: list[float]) -> dict[str, Any]:
    a = np.asarray(ms)
    return {"decisions": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3), "max_ms": round(float(a.max()), 3)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds of decisions per round and wire")
    ap.add_argument("--period-ms", type=int, default=20)
    ap.add_argument("--budget-ms", type=int, default=5)
    ap.add_argument("--out", default="results")
    args = ap.parse_args()
    wires: dict[str, list[float]] = {"tcp": [], "tls": []}
    rounds = []
    with tempfile.TemporaryDirectory() as d:
        write_certs(Path(d), ["localhost", "127.0.0.1"])
        for i in range(args.rounds):
            for wire in (("tcp", "tls") if i % 2 == 0 else ("tls", "tcp")):
                ms = one_round(wire, Path(d), args.seconds, args.period_ms, args.budget_ms)
                wires[wire] += ms
                rounds.append({"round": i, "wire": wire, **summary(ms)})
                print(json.dumps(rounds[-1]), flush=True)
    result = {"command": "python benchmarks/tls_latency.py " + " ".join(sys.argv[1:]),
              "machine": f"{platform.machine()}, {platform.python_version()}", "env": "frozenlake",
              "period_ms": args.period_ms, "budget_ms": args.budget_ms, "rounds": rounds,
              "tcp": summary(wires["tcp"]), "tls": summary(wires["tls"])}
    result["p99_ratio_tls_over_tcp"] = round(result["tls"]["p99_ms"] / result["tcp"]["p99_ms"], 3)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    Path(args.out, "tls_latency.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("tcp", "tls", "p99_ratio_tls_over_tcp")}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
