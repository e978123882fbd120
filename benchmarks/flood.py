"""Hostile-input flood: every key a node subscribes to, as fast as reasonable; the nodes must not crash
and must go on deciding.

Starts the simulator (real-time, 50 ms), the change detector and the agent (20 ms budget) as spawned
processes (``--env cartpole|frozenlake|cliffwalking``, ``--detect noise|estimate``), injects one real
change (to the current params: it only sets the run's change sequence number, so that replayed
changes are old, and gives the flood real estimates to replay) and waits for its estimate (the
agent keeps a fixed α = 0.5 so that it searches; ``--sweep`` lets it run its α sweep, which often
picks α = 1, no search), then:

1. **baseline** window (``--baseline-s``, default 20 s);
2. **flood** window (``--flood-s``, default 30 s): ``--rate`` messages/s (default 2000) spread over
   ``sim/state``, ``detector/estimate``, ``agent/decision``, ``control/change`` and ``sim/params``,
   each a seeded choice of the hostile kinds of :mod:`deadlines` (random bytes, empty, truncated
   msgpack, not a map, wrong types, missing / extra fields, NaN / ±inf, out-of-range params, unknown
   or wrong env, wrong run, wrong schema version or kind, oversized, 5000-element arrays, deep nesting,
   duplicate / out-of-order replays, far-future sequence numbers and steps, decisions for steps that
   do not exist or with actions that do not exist, observations the planner cannot use);
3. **recovery** window (``--recovery-s``, default 20 s); then one more real change, to check that the
   flood left nothing behind (the simulator applies it, the detector estimates it, the agent
   switches to it).

Decisions per second are the simulator's applied decisions (its ``NodeStatus``, polled every
``--bin-s``): the flood also publishes on ``agent/decision``, so counting Decision messages would
count the flood. Report (``OUT/flood.json``, figure ``OUT/flood.png``): messages tried (total, per
kind, per key), crashes (node processes that exited: must be 0), decisions/s before / during / after,
deadline misses per window, rejected counts per node and reason (in the flood window and in total),
RSS of each node, and the post-flood change.

Run: ``.venv/bin/python benchmarks/flood.py [--env cartpole] [--rate 2000] [--json] [--out results/daemon]``.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from loadkit import (
    KEY_NAMES,
    Flooder,
    Hostile,
    Nodes,
    Watcher,
    await_first_decision,
    brief,
    cpu_s,
    exit_on_sigterm,
    kinds_for,
    pyplot,
    rss_mb,
    save_figure,
    teardown,
    write_report,
)

from agent.nodes.harness import wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import ChangeCommand, NodeStatus
from schemas.wire import encode

#: A change to the params already in force (sets the run's change sequence number, changes nothing).
NO_OP_CHANGE = {"cartpole": {"gravity": "9.8"}, "frozenlake": {"p": "1"}, "cliffwalking": {"p": "0"}}
#: The real change after the flood.
AFTER_CHANGE = {"cartpole": {"gravity": "20"}, "frozenlake": {"p": "0.8"}, "cliffwalking": {"p": "0.1"}}
SIGMA = {"cartpole": "gravity=0.5", "frozenlake": "p=0.02", "cliffwalking": "p=0.02"}
NODES = ("simulator", "detector", "agent")


def subscriptions(detect: str) -> dict[str, tuple[str, ...]]:
    """The keys each node subscribes to (``schemas/keys.py`` names)."""
    return {"simulator": ("decision", "change"), "detector": ("state",) if detect == "estimate" else ("true_params",),
            "agent": ("state", "estimate")}


def hostile_mix(h: Hostile, seed: int, names: tuple[str, ...] = KEY_NAMES) -> Callable[[], tuple[str, str, bytes]]:
    """Uniform over keys, then uniform over that key's hostile kinds (seeded)."""
    r = random.Random(seed + 2)
    table = {n: kinds_for(n) for n in names}

    def make() -> tuple[str, str, bytes]:
        name = r.choice(names)
        kind = r.choice(table[name])
        return name, kind, h.payload(name, kind)

    return make


class Poller(threading.Thread):
    """Every ``every_s``: each node's status and RSS, timestamped (seconds since ``t0``)."""

    def __init__(self, session: Any, run: str, nodes: Nodes, t0: float, every_s: float = 1.0) -> None:
        super().__init__(daemon=True, name="poller")
        self.session, self.run_name, self.nodes, self.t0, self.every_s = session, run, nodes, t0, every_s
        self._halt = threading.Event()
        self.rows: list[dict[str, Any]] = []

    def run(self) -> None:
        while not self._halt.is_set():
            start = time.monotonic()
            row: dict[str, Any] = {"t": round(start - self.t0, 3)}
            for n in NODES:
                st = query_status(self.session, self.run_name, n, 0.5)
                if st is not None:
                    row[n] = {"decisions": st.decisions, "misses": st.deadline_misses,
                              "rejected": sum(v for k, v in st.rejected.items() if k != "dropped-stale-state")}
                pid = self.nodes.pid(n)
                row[f"rss_{n}"] = rss_mb(pid) if pid else None
                row[f"cpu_{n}"] = cpu_s(pid) if pid else None
            self.rows.append(row)
            self._halt.wait(max(0.0, self.every_s - (time.monotonic() - start)))

    def stop(self) -> None:
        self._halt.set()
        self.join(10)


def _snapshot(session: Any, run: str) -> dict[str, Any]:
    """Status of every node now (None for a node that does not answer)."""
    out: dict[str, Any] = {"t": time.monotonic()}
    for n in NODES:
        out[n] = query_status(session, run, n, 2.0)
    return out


def _rejected(st: NodeStatus | None) -> Counter[str]:
    return Counter({k: v for k, v in (st.rejected if st else {}).items() if k != "dropped-stale-state"})


def _delta(a: dict[str, Any], b: dict[str, Any], node: str, field: str) -> int | None:
    sa, sb = a.get(node), b.get(node)
    if sa is None or sb is None:
        return None
    return getattr(sb, field) - getattr(sa, field)


def _sleep_watching(nodes: Nodes, seconds: float, crashes: dict[str, tuple[int, float]], t0: float) -> None:
    """Sleep ``seconds``, noting any node that exits (and when)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for n, code in nodes.crashed().items():
            crashes.setdefault(n, (code, round(time.monotonic() - t0, 2)))
        time.sleep(0.1)


def measure(env: str = "cartpole", baseline_s: float = 20.0, flood_s: float = 30.0, recovery_s: float = 20.0,
            rate: float = 2000.0, seed: int = 0, out: str | Path = "results/daemon", run: str = "flood",
            detect: str = "noise", figures: bool = True, bin_s: float = 1.0, settle_s: float = 120.0,
            change_after: bool = True, sweep: bool = False, alpha: float = 0.5, startup_timeout_s: float = 180.0,
            progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the flood benchmark; writes ``OUT/flood.json`` (and ``OUT/flood.png``) and returns the report.

    The agent runs with a fixed ``alpha`` (``--no-sweep``) unless ``sweep``: after a change the sweep
    often picks α = 1 (greedy on Q, no search), which would leave the agent idle; a searching agent is
    the harder case. ``settle_s`` bounds the wait for the first change's estimate (and α, with a sweep).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    nodes = Nodes(env, run, out / "logs" / run)
    session = flood_session = None
    watcher: Watcher | None = None
    flooder: Flooder | None = None
    poller: Poller | None = None
    crashes: dict[str, tuple[int, float]] = {}
    try:
        nodes.start("simulator", "--sim-mode", "realtime", "--period-ms", "50", "--agent-budget-ms", "20",
                    "--wait-for-agent", str(startup_timeout_s), "--seed", str(seed))
        wait_for_port(nodes.ep)
        session = open_session(zenoh_config("peer", [nodes.ep], None))
        watcher = Watcher(session, run, env)
        watcher.subscribe()
        det_args = ["--detect", detect] + (["--sigma", SIGMA[env]] if detect == "noise" else [])
        nodes.start("detector", *det_args, "--seed", str(seed))
        nodes.start("agent", "--budget-ms", "20", "--period-ms", "50", "--seed", str(seed), "--alpha", str(alpha),
                    *(() if sweep else ("--no-sweep",)))
        say(f"nodes started on {nodes.ep}; waiting for the first decision")
        await_first_decision(nodes, watcher, startup_timeout_s)
        hostile = Hostile(run, env, watcher, seed)
        # the run's first change: later replays of it are old; in noise mode it gives real estimates to replay
        n_alpha, n_est = len(watcher.alphas), len(watcher.estimates)
        change = ChangeCommand(run=run, env=env, set=NO_OP_CHANGE[env], seq=int(time.time() * 1000))
        hostile.real_change = encode(change)
        session.put(keys.change(run), hostile.real_change)
        settled = detect != "noise" or _wait(lambda: len(watcher.estimates) > n_est, settle_s, nodes)
        if sweep and detect == "noise":
            settled = _wait(lambda: len(watcher.alphas) > n_alpha, settle_s, nodes)
        say(f"first change sent; {'settled' if settled else 'not settled'}; baseline {baseline_s:g} s")
        t0 = time.monotonic()
        poller = Poller(session, run, nodes, t0, bin_s)
        poller.start()
        snaps = [_snapshot(session, run)]
        _sleep_watching(nodes, baseline_s, crashes, t0)
        snaps.append(_snapshot(session, run))
        flood_session = open_session(zenoh_config("peer", [nodes.ep], None))
        flooder = Flooder(flood_session, run, rate, hostile_mix(hostile, seed))
        say(f"flood: {rate:g} msg/s for {flood_s:g} s")
        t_flood0 = time.monotonic()
        flooder.start()
        _sleep_watching(nodes, flood_s, crashes, t0)
        flooder.stop()
        t_flood1 = time.monotonic()
        snaps.append(_snapshot(session, run))
        say(f"flood over: {flooder.total} messages ({flooder.achieved_rate:.0f}/s); recovery {recovery_s:g} s")
        _sleep_watching(nodes, recovery_s, crashes, t0)
        snaps.append(_snapshot(session, run))
        poller.stop()
        after = _change_after(session, run, env, watcher, nodes, crashes, t0) if change_after else None
        final = _snapshot(session, run)
        for n, code in nodes.crashed().items():
            crashes.setdefault(n, (code, round(time.monotonic() - t0, 2)))
        nodes.stop_all()
        report = _report(env, detect, rate, seed, sweep, alpha, (baseline_s, flood_s, recovery_s), snaps, final,
                         flooder, poller, nodes, crashes, after, t0, (t_flood0, t_flood1), settled)
    finally:
        teardown((flooder, poller), watcher, (flood_session, session), nodes)
    return write_report(report, out / "flood.json", (lambda: flood_figure(report, out)) if figures else None)


def _wait(pred: Callable[[], bool], timeout_s: float, nodes: Nodes) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        if nodes.crashed():
            return False
        time.sleep(0.05)
    return False


def _change_after(session: Any, run: str, env: str, watcher: Watcher, nodes: Nodes,
                  crashes: dict[str, tuple[int, float]], t0: float, timeout_s: float = 20.0) -> dict[str, Any]:
    """A real change after the flood: does every node still follow it?"""
    sim0 = query_status(session, run, "simulator", 2.0)
    n_est = len(watcher.estimates)
    t = time.monotonic()
    session.put(keys.change(run), encode(ChangeCommand(run=run, env=env, set=AFTER_CHANGE[env],
                                                       seq=int(time.time() * 1000))))

    def sim_applied() -> bool:
        st = query_status(session, run, "simulator", 0.5)
        return st is not None and sim0 is not None and st.params_version > sim0.params_version

    applied = _wait(sim_applied, timeout_s, nodes)
    estimated = _wait(lambda: len(watcher.estimates) > n_est, timeout_s, nodes)
    seq = watcher.estimates[-1][1] if estimated else None

    def agent_updated() -> bool:
        st = query_status(session, run, "agent", 0.5)
        return st is not None and seq is not None and st.estimate_seq == seq

    updated = estimated and _wait(agent_updated, timeout_s, nodes)
    for n, code in nodes.crashed().items():
        crashes.setdefault(n, (code, round(time.monotonic() - t0, 2)))
    ag = query_status(session, run, "agent", 1.0)
    return {"set": AFTER_CHANGE[env], "applied_by_simulator": applied, "estimate_published": estimated,
            "agent_updated": bool(updated), "agent_params": ag.params if ag else None,
            "seconds": round(time.monotonic() - t, 2)}


def _report(env: str, detect: str, rate: float, seed: int, sweep: bool, alpha: float,
            windows: tuple[float, float, float], snaps: list[dict[str, Any]], final: dict[str, Any],
            flooder: Flooder, poller: Poller, nodes: Nodes,
            crashes: dict[str, tuple[int, float]], after: dict[str, Any] | None, t0: float,
            flood_t: tuple[float, float], settled: bool) -> dict[str, Any]:
    """The numbers of one flood run (see the module docstring)."""
    names = ("before", "during", "after")
    per_s: dict[str, float | None] = {}
    agent_per_s: dict[str, float | None] = {}
    misses: dict[str, int | None] = {}
    agent_over: dict[str, int | None] = {}
    for i, w in enumerate(names):
        a, b = snaps[i], snaps[i + 1]
        dt = b["t"] - a["t"]
        d = _delta(a, b, "simulator", "decisions")
        per_s[w] = round(d / dt, 2) if d is not None and dt > 0 else None
        d = _delta(a, b, "agent", "decisions")
        agent_per_s[w] = round(d / dt, 2) if d is not None and dt > 0 else None
        misses[w] = _delta(a, b, "simulator", "deadline_misses")
        agent_over[w] = _delta(a, b, "agent", "deadline_misses")
    during = {n: dict(sorted((_rejected(snaps[2][n]) - _rejected(snaps[1][n])).items())) for n in NODES}
    total = {n: dict(sorted(_rejected(final[n]).items())) for n in NODES}
    rows = poller.rows
    series = []
    for prev, row in zip(rows, rows[1:], strict=False):
        dt = row["t"] - prev["t"]
        item: dict[str, Any] = {"t": row["t"]}
        for n in NODES:
            if n in row and n in prev and dt > 0:
                item[f"{n}_decisions_per_s"] = round((row[n]["decisions"] - prev[n]["decisions"]) / dt, 2)
                item[f"{n}_misses_per_s"] = round((row[n]["misses"] - prev[n]["misses"]) / dt, 2)
                item[f"{n}_rejected_per_s"] = round((row[n]["rejected"] - prev[n]["rejected"]) / dt, 1)
            if row.get(f"cpu_{n}") is not None and prev.get(f"cpu_{n}") is not None and dt > 0:
                item[f"{n}_cpu"] = round((row[f"cpu_{n}"] - prev[f"cpu_{n}"]) / dt, 3)  # cores busy
        series.append(item)
    rss = {}
    for n in NODES:
        vals = [r[f"rss_{n}"] for r in rows if r.get(f"rss_{n}") is not None]
        rss[n] = {"start": round(vals[0], 1), "end": round(vals[-1], 1), "max": round(max(vals), 1)} if vals else None
    lo, hi = flood_t[0] - t0, flood_t[1] - t0
    cpu: dict[str, dict[str, float | None]] = {}
    for n in NODES:
        parts = {"before": [x for x in series if x["t"] <= lo], "during": [x for x in series if lo < x["t"] <= hi],
                 "after": [x for x in series if x["t"] > hi]}
        cpu[n] = {w: round(sum(x[f"{n}_cpu"] for x in v) / len(v), 3) if v and all(f"{n}_cpu" in x for x in v)
                  else None for w, v in parts.items()}
    return {
        "env": env, "detect": detect, "rate_target": rate, "seed": seed, "agent_sweep": sweep, "agent_alpha": alpha,
        "windows_s": dict(zip(names, windows, strict=True)),
        "flood_window_s": [round(flood_t[0] - t0, 2), round(flood_t[1] - t0, 2)],
        "first_sweep_settled": settled,
        "messages_tried": {"total": flooder.total, "achieved_rate": round(flooder.achieved_rate, 1),
                           "by_key": dict(sorted(flooder.sent_by_key.items())),
                           "by_kind": dict(sorted(flooder.sent.items())), "errors": dict(flooder.errors)},
        "subscriptions": subscriptions(detect),
        "crashes": {n: {"exit_code": c, "at_s": t} for n, (c, t) in crashes.items()},
        "exit_codes": dict(nodes.exit_codes),
        "decisions_per_s": per_s,  # applied by the simulator
        "agent_decisions_per_s": agent_per_s,  # published by the agent
        "deadline_misses": misses,  # simulator side: no decision by the next tick
        "agent_over_budget": agent_over,
        "rejected_during_flood": during,
        "rejected_total": total,
        "change_after_flood": after,
        "rss_mb": rss,
        "cpu_cores": cpu,  # mean share of a core each node used, per window
        "series": series,
    }


def flood_figure(report: dict[str, Any], out: Path) -> list[str]:
    """Decisions/s (applied by the simulator) and rejected messages/s over time, the flood window shaded."""
    plt = pyplot()
    s = report["series"]
    fig, a1 = plt.subplots(figsize=(9, 4.2))
    t = [r["t"] for r in s]
    a1.plot(t, [r.get("simulator_decisions_per_s") for r in s], color="tab:blue", label="decisions/s (applied)")
    a1.plot(t, [r.get("simulator_misses_per_s") for r in s], color="tab:red", label="deadline misses/s")
    a1.set_xlabel("time (s)")
    a1.set_ylabel("per second")
    a1.set_ylim(bottom=0)
    lo, hi = report["flood_window_s"]
    a1.axvspan(lo, hi, color="tab:orange", alpha=0.15, label="flood")
    a2 = a1.twinx()
    a2.plot(t, [sum(r.get(f"{n}_rejected_per_s", 0) or 0 for n in NODES) for r in s], color="tab:gray", ls=":",
            label="rejected msgs/s (all nodes)")
    a2.set_ylabel("rejected messages/s")
    a2.set_ylim(bottom=0)
    h1, l1 = a1.get_legend_handles_labels()
    h2, l2 = a2.get_legend_handles_labels()
    a1.legend(h1 + h2, l1 + l2, loc="center left", fontsize=8)
    m = report["messages_tried"]
    d = report["decisions_per_s"]
    a1.set_title(f"{report['env']} flood: {m['total']} hostile messages ({m['achieved_rate']:.0f}/s), "
                 f"crashes {len(report['crashes'])}; decisions/s {d['before']} / {d['during']} / {d['after']}",
                 fontsize=9)
    return [save_figure(fig, str(out / "flood.png"))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="cartpole", choices=("cartpole", "frozenlake", "cliffwalking"))
    ap.add_argument("--detect", default="noise", choices=("noise", "estimate"))
    ap.add_argument("--baseline-s", type=float, default=20.0)
    ap.add_argument("--flood-s", type=float, default=30.0)
    ap.add_argument("--recovery-s", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=2000.0, help="hostile messages per second, all keys together")
    ap.add_argument("--bin-s", type=float, default=1.0, help="status polling interval")
    ap.add_argument("--sweep", action="store_true", help="let the agent run its α sweep on changes (default: fixed α)")
    ap.add_argument("--alpha", type=float, default=0.5, help="the agent's α (default 0.5: it searches)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/daemon")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--json", action="store_true", help="print one JSON line (the report without time series)")
    args = ap.parse_args(argv)
    exit_on_sigterm()
    say = None if args.json else (lambda s: print(f"  {s}", file=sys.stderr, flush=True))
    r = measure(args.env, args.baseline_s, args.flood_s, args.recovery_s, args.rate, args.seed, args.out,
                detect=args.detect, figures=not args.no_figures, bin_s=args.bin_s, sweep=args.sweep, alpha=args.alpha,
                progress=say)
    if args.json:
        print(json.dumps(brief(r)))
    else:
        m, d = r["messages_tried"], r["decisions_per_s"]
        print(f"{r['env']}: {m['total']} hostile messages ({m['achieved_rate']:.0f}/s) over "
              f"{len(m['by_kind'])} kinds; crashes: {r['crashes'] or 0}")
        print(f"decisions/s before / during / after: {d['before']} / {d['during']} / {d['after']}; deadline misses "
              f"{r['deadline_misses']}")
        for n, rej in r["rejected_during_flood"].items():
            print(f"  {n} rejected during the flood: {rej}")
        print(f"change after the flood: {r['change_after_flood']} -> {args.out}/flood.json")
    return 0 if not r["crashes"] else 1


if __name__ == "__main__":
    sys.exit(main())
