"""Resident memory of the agent and the dashboard under a flood of oversized garbage.

Starts a FrozenLake run (simulator, detector, agent) and ``pamcts dashboard`` as processes, waits for decisions,
then publishes ``--rounds`` rounds of ``--per-round`` messages of ``--mb`` MB of random bytes, alternately on
``sim/state`` and ``detector/estimate``, and reads each process's RSS (psutil) before the flood and after every
round (after ``--settle-s``). Also reads every node's rejection counts, so that each garbage message is seen
refused, and checks that decisions go on. Defaults: 6 rounds of 20 messages of 10 MB (120 in all).

Run: ``.venv/bin/python benchmarks/garbage_rss.py [--out results]`` (writes ``OUT/garbage_rss.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import psutil

from agent.nodes.harness import free_port, spawn_cli, stop_children, wait_for, wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys


def _rss_mb(p: Any) -> float:
    return psutil.Process(p.pid).memory_info().rss / 2**20


def _applied(session: Any, run: str) -> int:
    """Decisions the simulator has applied (0 while it does not answer)."""
    st = query_status(session, run, "simulator", 1.0)
    return 0 if st is None else st.decisions


def _rejected(session: Any, run: str) -> dict[str, dict[str, int]]:
    """Every node's rejections by reason."""
    out = {}
    for node in ("simulator", "detector", "agent"):
        st = query_status(session, run, node, 5.0)
        out[node] = dict(st.rejected) if st is not None else {}
    return out


def measure(rounds: int, per_round: int, mb: float, settle_s: float, run: str = "garbage") -> dict[str, Any]:
    """RSS per round of the agent and the dashboard, rejections and decisions before and after."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = {"simulator": spawn_cli(["simulator", "--env", "frozenlake", "--run", run, "--listen", ep])}
    wait_for_port(ep)
    for node in ("detector", "agent"):
        procs[node] = spawn_cli([node, "--env", "frozenlake", "--run", run, "--connect", ep])
    procs["dashboard"] = spawn_cli(["dashboard", "--run", run, "--connect", ep, "--port", "0"])
    w = open_session(zenoh_config("peer", [ep], None))
    out: dict[str, Any] = {"rounds": rounds, "per_round": per_round, "mb": mb, "rss_mb": {"agent": [], "dashboard": []}}
    try:
        assert wait_for(lambda: _applied(w, run) > 20, 120), "no decisions"
        time.sleep(settle_s)
        rej0, dec0 = _rejected(w, run), _applied(w, run)
        for name in out["rss_mb"]:
            out["rss_mb"][name].append(round(_rss_mb(procs[name]), 1))
        junk = os.urandom(int(mb * 2**20))
        for _ in range(rounds):
            for i in range(per_round):
                w.put(keys.state(run) if i % 2 == 0 else keys.estimate(run), junk)
            time.sleep(settle_s)
            for name in out["rss_mb"]:
                out["rss_mb"][name].append(round(_rss_mb(procs[name]), 1))
        rej1, dec1 = _rejected(w, run), _applied(w, run)
        out["rejected_during"] = {k: {r: n - rej0[k].get(r, 0) for r, n in rej1[k].items() if n > rej0[k].get(r, 0)}
                                  for k in rej1}
        out["decisions_during"] = dec1 - dec0
        out["growth_mb"] = {k: round(v[-1] - v[0], 1) for k, v in out["rss_mb"].items()}
        out["crashed"] = [k for k, p in procs.items() if p.poll() is not None]
    finally:
        w.close()
        stop_children(list(procs.values()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--per-round", type=int, default=20)
    ap.add_argument("--mb", type=float, default=10.0)
    ap.add_argument("--settle-s", type=float, default=3.0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    res = measure(args.rounds, args.per_round, args.mb, args.settle_s)
    res["command"] = " ".join([".venv/bin/python benchmarks/garbage_rss.py", *sys.argv[1:]])
    if args.out:
        (args.out / "garbage_rss.json").write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
