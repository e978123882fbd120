"""Decision quality of the daemon with default options: success after a change, over many episodes.

It spawns the three nodes as ``python -m agent.cli`` processes (what ``pamcts simulator|detector|agent``
run, every option at its default but the ones below) on a free 127.0.0.1 port: the simulator in real
time (50 ms period; ``--lockstep`` steps as soon as each decision arrives, so the α sweep after the
change takes up more of the episodes), the detector with the spec's example σ, and the agent. It
waits for ``--before`` episodes, injects the change, and counts the episode returns per params
version from the simulator's states (an episode in progress at the change counts for the new
version) until ``--episodes`` have ended after it. Writes ``OUT`` (default ``results/daemon_quality_<env>.json``).

Run from the repository root::

    .venv/bin/python benchmarks/daemon_quality.py --env cliffwalking --set p=0.2 --episodes 300
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from loadkit import Nodes, wait_for_token

from agent.envs import get
from agent.nodes.episodes import EpisodeTally
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, State
from schemas.wire import decode, encode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="cliffwalking")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="the change (default: the spec's)")
    ap.add_argument("--before", type=int, default=20, help="episodes before the change")
    ap.add_argument("--episodes", type=int, default=300, help="episodes after the change")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lockstep", action="store_true", help="the simulator in lockstep instead of real time")
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--out")
    args = ap.parse_args()
    spec = get(args.env)
    change = dict(s.split("=", 1) for s in args.set) or dict(spec.example_change)
    run = f"dq{args.env[:6]}"
    log_dir = Path(tempfile.mkdtemp(prefix="pamcts-dq-"))
    nodes = Nodes(args.env, run, log_dir)
    session = open_session(zenoh_config("peer", [nodes.ep], None))
    tally, lock, alphas = EpisodeTally(), threading.Lock(), []
    t0 = time.monotonic()

    def on_state(sample) -> None:
        with lock:
            tally.observe(decode(State, sample.payload.to_bytes()))

    def on_alpha(sample) -> None:
        with lock:
            alphas.append(decode(AlphaSelected, sample.payload.to_bytes()).model_dump(mode="json"))

    session.declare_subscriber(keys.state(run), on_state)
    session.declare_subscriber(keys.alpha(run), on_alpha)

    def ended(version: int) -> int:
        with lock:
            t = tally.versions.get(version)
            return len(t.returns) if t else 0

    try:
        mode = ["--sim-mode", "lockstep"] if args.lockstep else []
        nodes.start("simulator", *mode, "--seed", str(args.seed), "--wait-for-agent", "120")
        sigma = [x for k, v in spec.estimation.example_sigma.items() for x in ("--sigma", f"{k}={v}")]
        nodes.start("detector", *sigma, "--seed", str(args.seed))
        nodes.start("agent", "--seed", str(args.seed))
        for node in ("simulator", "detector", "agent"):
            wait_for_token(session, run, node, nodes, 180.0)
        while ended(0) < args.before:
            if nodes.crashed() or time.monotonic() - t0 > args.timeout:
                raise RuntimeError(f"no progress before the change: {nodes.crashed()}")
            time.sleep(0.2)
        seq = 1
        session.put(keys.change(run), encode(ChangeCommand(run=run, env=args.env, set=change, seq=seq)))
        while ended(seq) < args.episodes:
            if nodes.crashed() or time.monotonic() - t0 > args.timeout:
                raise RuntimeError(f"stopped after {ended(seq)} episodes: {nodes.crashed()}")
            time.sleep(0.5)
        agent = query_status(session, run, "agent", 5.0)
        sim = query_status(session, run, "simulator", 5.0)
    finally:
        session.close()
        nodes.stop_all()
    with lock:
        summary = tally.summary()
    out = {"env": args.env, "change": change, "seed": args.seed, "lockstep": args.lockstep,
           "returns_by_version": summary, "alpha_selected": alphas,
           "agent_decisions": agent.decisions if agent else None,
           "deadline_misses": sim.deadline_misses if sim else None, "wall_s": time.monotonic() - t0,
           "load_avg": os.getloadavg(), "command": " ".join(["python", *sys.argv])}
    path = Path(args.out or f"results/daemon_quality_{args.env}.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    after = summary[str(seq)]
    print(f"{args.env} after {change}: {after['episodes']} episodes, mean return {after['mean_return']:.3f} ± "
          f"{after['stderr']:.3f}; α {[a['alpha'] for a in alphas]}; written to {path}")


if __name__ == "__main__":
    main()
