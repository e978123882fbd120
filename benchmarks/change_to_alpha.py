"""Change → α: the time from injecting a parameter change to the agent's ``AlphaSelected`` for it.

For each environment it spawns the three nodes as ``python -m agent.cli`` processes (what ``pamcts
simulator|detector|agent`` run) on a free 127.0.0.1 port, peer mode, multicast scouting off: the
simulator in real time (50 ms period), the detector (noise model, the spec's example σ) and the agent
(20 ms budget, the default α sweep). Once all three are alive it injects ``--changes`` changes one
after the other, as ``pamcts inject`` does (a ``ChangeCommand`` on ``control/change``), each once
the α of the previous one is published, and measures per change: inject → the detector's estimate
seen, inject → the agent's ``AlphaSelected`` for that estimate's version seen (this process's
monotonic clock), and the sweep time the agent reports (``sweep_ms``).

Prints median / max per environment and writes ``OUT`` (default ``results/change_to_alpha.json``).

Run from the repository root::

    .venv/bin/python benchmarks/change_to_alpha.py                    # frozenlake, cliffwalking, cartpole
    .venv/bin/python benchmarks/change_to_alpha.py --env cartpole --changes 5
    .venv/bin/python benchmarks/change_to_alpha.py --load 2 --out results/change_to_alpha_loaded.json

``--load N``: N processes that spin on a core each run beside the nodes for the whole measurement (a loaded
machine: the α sweep runs at the lowest priority, ``SCHED_IDLE``, so it waits for a free core).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from loadkit import Nodes, wait_for_token

from agent.envs import get
from agent.nodes.runtime import open_session, zenoh_config
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, ParamEstimate
from schemas.wire import decode, encode

#: the changes cycled through, per environment (each differs from the one before)
CHANGES = {
    "frozenlake": ("p", ("0.6", "0.7", "19/30", "0.8", "0.5")),
    "cliffwalking": ("p", ("0.2", "0.1", "0.3", "0.05", "0.15")),
    "cartpole": ("gravity", ("50", "20", "9.8", "30", "15")),
    "lunarlander": ("wind_power", ("15", "10", "20", "0", "5")),
}
TARGET_S = {"frozenlake": 0.5, "cliffwalking": 0.5, "cartpole": 2.0}


class Listener:
    """The estimates and α events of a run, with this process's monotonic arrival time."""

    def __init__(self, session: Any, run: str) -> None:
        self.cv = threading.Condition()
        self.estimates: list[tuple[float, ParamEstimate]] = []
        self.alphas: list[tuple[float, AlphaSelected]] = []
        session.declare_subscriber(keys.estimate(run), lambda s: self._add(self.estimates, ParamEstimate, s))
        session.declare_subscriber(keys.alpha(run), lambda s: self._add(self.alphas, AlphaSelected, s))

    def _add(self, into: list, cls: Any, sample: Any) -> None:
        t = time.monotonic()
        with self.cv:
            into.append((t, decode(cls, sample.payload.to_bytes())))
            self.cv.notify_all()

    def wait(self, pred: Any, timeout_s: float) -> Any:
        end = time.monotonic() + timeout_s
        with self.cv:
            while (r := pred()) is None:
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.cv.wait(left)
            return r


def stats(xs: list[float]) -> dict[str, float | None]:
    if not xs:
        return {"n": 0, "median": None, "max": None, "min": None}
    return {"n": len(xs), "median": round(statistics.median(xs), 4), "max": round(max(xs), 4),
            "min": round(min(xs), 4)}


def measure_env(env: str, changes: int, log_dir: Path, timeout_s: float = 60.0, seed: int = 0) -> dict[str, Any]:
    """The three nodes of ``env``; ``changes`` injections, each once the previous one's α is out."""
    run = f"c2a{env[:4]}"
    nodes = Nodes(env, run, log_dir / env)
    spec = get(env)
    session = open_session(zenoh_config("peer", [nodes.ep], None))
    listener = Listener(session, run)
    rows: list[dict[str, Any]] = []
    load_before = os.getloadavg()
    try:
        t_start = time.monotonic()
        nodes.start("simulator", "--seed", str(seed))
        sigma = [f"{k}={v}" for k, v in spec.estimation.example_sigma.items()]
        nodes.start("detector", *(["--sigma", *sigma] if sigma else []), "--seed", str(seed))
        nodes.start("agent", "--seed", str(seed))
        for node in ("simulator", "detector", "agent"):
            wait_for_token(session, run, node, nodes, 180.0)
        startup_s = time.monotonic() - t_start
        time.sleep(1.0)  # decisions flowing
        key, values = CHANGES[env]
        for i in range(changes):
            value = values[i % len(values)]
            n_est = len(listener.estimates)
            cmd = ChangeCommand(run=run, env=env, set={key: value}, seq=int(time.time() * 1000))
            t0 = time.monotonic()
            session.put(keys.change(run), encode(cmd), encoding="application/msgpack")
            est = listener.wait(lambda n=n_est, t0=t0: next((e for e in listener.estimates[n:] if e[0] >= t0), None),
                                timeout_s)
            if est is None:
                raise RuntimeError(f"{env}: no estimate {timeout_s} s after the change {key}={value}: "
                                   f"{nodes.stderr_tail('detector', 800)}")
            version = est[1].version  # the one AlphaSelected names
            alpha = listener.wait(lambda v=version: next((a for a in listener.alphas if a[1].params_version == v),
                                                         None), timeout_s)
            if alpha is None:
                raise RuntimeError(f"{env}: no AlphaSelected for v{version} after {timeout_s} s: "
                                   f"{nodes.stderr_tail('agent', 800)}")
            rows.append({"change": f"{key}={value}", "params_version": version,
                         "inject_to_estimate_s": round(est[0] - t0, 4), "inject_to_alpha_s": round(alpha[0] - t0, 4),
                         "sweep_ms": round(alpha[1].sweep_ms, 2), "alpha": alpha[1].alpha})
            print(f"{env:>12} {i + 1:>2} {key}={value:<6} estimate {est[0] - t0:6.3f} s  α {alpha[1].alpha:<4} "
                  f"{alpha[0] - t0:6.3f} s (sweep {alpha[1].sweep_ms:6.1f} ms)", flush=True)
            time.sleep(0.2)
        crashed = nodes.crashed()
        if crashed:
            raise RuntimeError(f"{env}: nodes exited during the run: {crashed}")
    finally:
        nodes.stop_all()
        session.close()
    c2a = [r["inject_to_alpha_s"] for r in rows]
    return {"env": env, "changes": len(rows), "startup_s": round(startup_s, 2),
            "inject_to_alpha_s": stats(c2a), "inject_to_estimate_s": stats([r["inject_to_estimate_s"] for r in rows]),
            "sweep_ms": stats([r["sweep_ms"] for r in rows]), "target_s": TARGET_S.get(env),
            "met": bool(c2a) and max(c2a) <= TARGET_S.get(env, float("inf")),
            "loadavg_1min_before_after": [round(load_before[0], 2), round(os.getloadavg()[0], 2)], "rows": rows}


def _spin() -> None:  # pragma: no cover (a child process)
    while True:
        pass


def _load(n: int) -> list[Any]:
    """``n`` processes that each keep a core busy (spawned: no Zenoh session is forked)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_spin, daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    return procs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", action="append", choices=sorted(CHANGES), help="repeatable (default: all three)")
    ap.add_argument("--changes", type=int, default=20, help="changes per environment (default 20)")
    ap.add_argument("--out", default="results/change_to_alpha.json")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--load", type=int, default=0, help="processes spinning beside the nodes (default 0: none)")
    args = ap.parse_args(argv)
    envs = args.env or ["frozenlake", "cliffwalking", "cartpole"]
    spinners = _load(args.load)
    try:
        with tempfile.TemporaryDirectory(prefix="c2a-logs-") as logs:
            results = [measure_env(env, args.changes, Path(logs), seed=args.seed) for env in envs]
    finally:
        for p in spinners:
            p.terminate()
    report = {"benchmark": "inject -> AlphaSelected", "command": " ".join(["benchmarks/change_to_alpha.py",
                                                                          *(argv or sys.argv[1:])]),
              "date": time.strftime("%Y-%m-%d"), "machine": f"{platform.machine()}, {_cpus()} CPUs",
              "simulator": "realtime, 50 ms period", "agent": "20 ms budget, default sweep", "load": args.load,
              "envs": results}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    for r in results:
        s = r["inject_to_alpha_s"]
        print(f"{r['env']:>12}: inject → α median {s['median']:.3f} s, max {s['max']:.3f} s over {r['changes']} "
              f"changes (target {r['target_s']} s: {'met' if r['met'] else 'NOT met'}); sweep median "
              f"{r['sweep_ms']['median']} ms")
    print(f"wrote {out}")
    return 0 if all(r["met"] for r in results) else 1


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 0)


if __name__ == "__main__":
    sys.exit(main())
