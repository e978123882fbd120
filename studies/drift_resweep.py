"""The agent daemon's re-sweep rule on a drifting world: how often α is swept, selected, and how stale it is.

For each rule (``--resweep-s`` S, ``--resweep-move`` D) it runs the three nodes in this process over
Zenoh on 127.0.0.1 (peer, multicast off): a real-time simulator (50 ms period) whose FrozenLake 4x4
intended-move probability drifts by ``--rate`` every step across episodes (``--drift p=RATE
--drift-persist``), the detector in drift mode (``--drift-episodes continue``) and the agent (20 ms
budget, the default α sweep). Over ``--seconds`` it counts the estimates, the sweeps started (jobs
handed to the sweep worker), the α selections (sweeps that ended), and for every decision the
*α staleness*: the distance (:func:`agent.online.distance`) between the params the decision
planned on and the params the α in use was swept for (before the first selection: the start params).

Run from the repository root::

    .venv/bin/python studies/drift_resweep.py --seconds 30 --out results/drift_resweep.md
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from pathlib import Path
from typing import Any

from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import free_port
from agent.nodes.runtime import open_session, zenoh_config
from agent.online import ResweepRule, distance
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import AlphaSelected, Decision, ParamEstimate
from schemas.wire import decode
from simulator_node.node import SimulatorNode

RULES = ((0.0, 0.0), (0.0, 0.05), (0.0, 0.1), (2.0, 0.1), (2.0, 0.0))


def one_run(rule: tuple[float, float], seconds: float, rate: float, run: str) -> dict[str, Any]:
    """The three nodes for ``seconds`` under the re-sweep rule ``(resweep_s, resweep_move)``."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(zenoh_config("peer", None, [ep]))]
    sessions += [open_session(zenoh_config("peer", [ep], None)) for _ in range(3)]
    sets = {"map": "4x4"}
    sim = SimulatorNode("frozenlake", run, sessions[0], period_ms=50.0, sets=sets, drift=[f"p={rate!r}"],
                        drift_persist=True, wait_for_agent_s=60.0)
    det = DetectorNode("frozenlake", run, sessions[1], mode="drift", sets=sets, drift_episodes="continue")
    agent = AgentDaemon("frozenlake", run, sessions[2], budget_ms=20.0, period_ms=50.0, sets=sets, alpha="auto",
                        resweep=ResweepRule(move=rule[1], seconds=rule[0]))  # "auto": the tabular preset fixes α
    estimates: dict[int, dict] = {}
    alphas: list[tuple[float, AlphaSelected]] = []  # (arrival time, message)
    decisions: list[tuple[float, Decision]] = []
    lock = threading.Lock()

    def keep(kind: type, into: Any) -> Any:
        def cb(sample: Any) -> None:
            msg = decode(kind, sample.payload.to_bytes())
            with lock:
                into((time.monotonic(), msg))
        return cb

    sessions[3].declare_subscriber(keys.estimate(run), keep(ParamEstimate, lambda tm: estimates.__setitem__(
        tm[1].seq, tm[1].params)))
    sessions[3].declare_subscriber(keys.alpha(run), keep(AlphaSelected, alphas.append))
    sessions[3].declare_subscriber(keys.decision(run), keep(Decision, decisions.append))
    stop = threading.Event()
    threads = [threading.Thread(target=n.serve, args=(stop,), daemon=True) for n in (sim, det, agent)]
    for t in threads:
        t.start()
    time.sleep(seconds)
    stop.set()
    for t in threads:
        t.join(5)
    started = agent.worker.submitted if agent.worker is not None else 0
    for n in (agent, det, sim):
        n.close()
    for s in sessions:
        s.close()
    start = sim.spec.make_params(sets).to_dict()
    stale, current = [], None
    pending = list(alphas)
    with lock:
        for at, d in decisions:  # the α in use: the last one selected before the decision arrived
            while pending and pending[0][0] <= at:
                current = pending.pop(0)[1]
            planned = estimates.get(d.params_version, start)
            swept = estimates.get(current.params_version, start) if current else start
            stale.append(distance(planned, swept))
    sweep_ms = [a.sweep_ms for _, a in alphas]
    return {"estimates": len(estimates), "started": started, "selected": len(alphas), "decisions": len(decisions),
            "stale_mean": statistics.fmean(stale) if stale else float("nan"),
            "stale_max": max(stale) if stale else float("nan"),
            "sweep_ms": statistics.median(sweep_ms) if sweep_ms else float("nan"),
            "misses": agent.misses}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rate", type=float, default=-0.001, help="change of p per step")
    parser.add_argument("--out", default="")
    args = parser.parse_args()
    lines = ["# The agent's re-sweep rule on a drifting FrozenLake", "",
             f"Command: `.venv/bin/python studies/drift_resweep.py --seconds {args.seconds:g} --rate {args.rate:g}"
             + (f" --out {args.out}`" if args.out else "`"), "",
             f"FrozenLake 4x4, p {args.rate:+g} every step across episodes from 1, simulator period 50 ms, agent "
             f"budget 20 ms, default α sweep; {args.seconds:g} s per rule, one run each, on a loaded 2-core "
             "machine. α staleness: distance between the params a decision planned on and those its α was "
             "swept for.", "",
             "| resweep_s | resweep_move | estimates | sweeps started | α selected | median sweep ms | "
             "α staleness mean | max | decisions | deadline misses |", "|---|---|---|---|---|---|---|---|---|---|"]
    for i, rule in enumerate(RULES):
        r = one_run(rule, args.seconds, args.rate, f"resweep{i}")
        lines.append(f"| {rule[0]:g} | {rule[1]:g} | {r['estimates']} | {r['started']} | {r['selected']} | "
                     f"{r['sweep_ms']:.0f} | {r['stale_mean']:.3f} | {r['stale_max']:.3f} | {r['decisions']} | "
                     f"{r['misses']} |")
        print(lines[-1], flush=True)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
