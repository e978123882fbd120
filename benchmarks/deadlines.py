"""Deadlines, latency and memory of the three nodes under load: α sweeps running and a message flood.

Launches the simulator (real-time, ``--period-ms``), the change detector (noise model) and the agent
(``--budget-ms``) for CartPole as spawned processes on a free 127.0.0.1 port, plus, in this process:

* a **change injector**: gravity 20 → 50 → 9.8 → 20 … through ``control/change`` (as ``pamcts inject``
  does), the next change as soon as the agent has published the α of the previous one, so that the
  agent's α sweep (its own spawned process) runs nearly all the time. The fraction of the run with a
  sweep running is measured twice: from the message times (estimate seen → ``AlphaSelected`` seen, or
  → the next estimate when a sweep is cancelled) and by sampling the agent's child processes;
* a **flooder**: ``--flood-rate`` extra messages per second (default 200/s, 10× the simulator's one
  state per 50 ms) on the keys the agent subscribes to (``sim/state``, ``detector/estimate``): half
  valid but superseded or duplicate states and estimates (replays of real ones), half malformed
  (random bytes, truncated msgpack, wrong schema version, NaN, wrong types, oversized, …).

For every decision it records the decision time (the ``Decision``'s ``decision_ms``), whether the
deadline was met, and the end-to-end latency (the state's ``wall_time``, set by the simulator when it
publishes, to the decision's arrival at this process; same machine, same clock). It samples the
nodes' RSS (``/proc/<pid>/status`` VmRSS) and status counters every ``--sample-s`` seconds.

Report (``OUT/deadlines.json``; ``OUT/deadlines_decisions.csv`` has one row per decision; figures
``deadlines_decision_ms.png``, ``deadlines_e2e_cdf.png``, ``deadlines_rss.png``): decisions, deadline
misses (agent side: over budget; simulator side: no decision by the next tick), decision-time and
e2e p50 / p99 / max, states dropped as superseded (the agent's ``dropped-stale-state``), rejected
messages per node and reason, RSS at start / end / max, and the accounting of every real state
(decided, dropped as superseded, or a terminal state that needs no decision).

``--burst``: the agent alone (``--iteration-cap 0``: every decision searches its whole budget), fed valid
new-step states every ``--burst-interval-ms`` (default 2 ms,
10× faster than it can decide) by this process acting as the simulator: the agent decides on the
latest state only, so the drop count rises while memory stays flat (``OUT/burst.json``,
``OUT/burst.png``).

Run::

    .venv/bin/python benchmarks/deadlines.py                      # 10,000 decisions (~8.5 min)
    .venv/bin/python benchmarks/deadlines.py --soak-s 600         # 10k decisions and at least 10 min
    .venv/bin/python benchmarks/deadlines.py --decisions 1000 --json
    .venv/bin/python benchmarks/deadlines.py --burst --burst-s 60
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from loadkit import (
    ChangeInjector,
    Flooder,
    Hostile,
    Nodes,
    Sampler,
    Watcher,
    await_first_decision,
    brief,
    deadline_mix,
    exit_on_sigterm,
    node_status_of,
    pyplot,
    rejected_of,
    save_figure,
    stats,
    steal_report,
    sweep_fraction,
    teardown,
    wait_for_token,
    wait_until,
    write_report,
)

from agent.nodes.harness import free_port, wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import (
    NodeStatus,
    State,
)
from schemas.wire import encode


def measure(decisions: int = 10_000, budget_ms: float = 20.0, period_ms: float = 50.0, flood_rate: float = 200.0,
            flood: bool = True, sweep_load: bool = True, soak_s: float = 0.0, out: str | Path = "results/daemon",
            seed: int = 0, run: str = "deadlines", figures: bool = True, sample_s: float = 2.0,
            startup_timeout_s: float = 180.0, stall_timeout_s: float = 60.0,
            progress: Callable[[str], None] | None = None, rt_priority: int | None = None) -> dict[str, Any]:
    """Run the deadlines benchmark; writes ``OUT/deadlines.json`` (+ CSV, figures) and returns the report.

    ``rt_priority``: run the nodes under SCHED_FIFO (the simulator one level above the agent and the
    detector), as ``--rt-priority`` does; None: the normal policy.

    Ends once ``decisions`` decisions have arrived and at least ``soak_s`` seconds have passed since the
    first one (or when a node exits, or no decision arrives for ``stall_timeout_s``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sys.setswitchinterval(0.0005)  # this process timestamps decisions: keep its GIL hand-overs short
    say = progress or (lambda s: None)
    cfg = dict(env="cartpole", decisions_target=decisions, budget_ms=budget_ms, period_ms=period_ms, flood=flood,
               flood_rate=flood_rate if flood else 0.0, sweep_load=sweep_load, soak_s=soak_s, seed=seed, run=run,
               rt_priority=rt_priority)
    nodes = Nodes("cartpole", run, out / "logs" / run)

    def rt(level: int) -> list[str]:
        return [] if rt_priority is None else ["--rt-priority", str(min(99, rt_priority + level))]

    session = flood_session = None
    watcher: Watcher | None = None
    flooder: Flooder | None = None
    injector: ChangeInjector | None = None
    sampler: Sampler | None = None
    try:
        nodes.start("simulator", "--sim-mode", "realtime", "--period-ms", str(period_ms), "--agent-budget-ms",
                    str(budget_ms), "--wait-for-agent", str(startup_timeout_s), "--seed", str(seed), *rt(1))
        wait_for_port(nodes.ep)
        session = open_session(zenoh_config("peer", [nodes.ep], None))
        watcher = Watcher(session, run, "cartpole")
        watcher.subscribe()
        nodes.start("detector", "--sigma", "gravity=0.5", "--seed", str(seed), *rt(0))
        # α 0.5 from the start: the agent searches at every decision (at gravity 9.8 it would start at α = 1,
        # the stale policy alone, and the deadlines would not be the search's)
        nodes.start("agent", "--budget-ms", str(budget_ms), "--period-ms", str(period_ms), "--seed", str(seed),
                    "--alpha", "0.5", *rt(0))
        say(f"nodes started on {nodes.ep}; waiting for the first decision")
        await_first_decision(nodes, watcher, startup_timeout_s)
        t0 = time.monotonic()
        sampler = Sampler(session, run, nodes, every_s=sample_s)
        sampler.t0 = t0
        sampler.start()
        if sweep_load:
            injector = ChangeInjector(session, run, watcher)
            injector.start()
        if flood:
            flood_session = open_session(zenoh_config("peer", [nodes.ep], None))
            hostile = Hostile(run, "cartpole", watcher, seed)
            flooder = Flooder(flood_session, run, flood_rate, deadline_mix(hostile, seed))
            flooder.start()
        crashes: dict[str, int] = {}
        last_n, last_progress, next_say = 0, time.monotonic(), time.monotonic() + 10
        stalled = False
        while True:
            now = time.monotonic()
            with watcher.lock:
                n = len(watcher.decisions)
            if n >= decisions and now - t0 >= soak_s:
                break
            crashes = nodes.crashed()
            if crashes:
                break
            if n > last_n:
                last_n, last_progress = n, now
            elif now - last_progress > stall_timeout_s:
                stalled = True
                break
            if now >= next_say:
                say(f"{n} decisions, {now - t0:.0f} s")
                next_say = now + 10
            time.sleep(0.1)
        t1 = time.monotonic()
        if flooder is not None:
            flooder.stop()
        if injector is not None:
            injector.stop()
        time.sleep(0.3)
        sim_st = node_status_of(session, run, "simulator")
        crashes = crashes or nodes.crashed()
        nodes.stop("simulator")  # no state after this one: the agent drains its mailbox
        time.sleep(1.0)
        agent_st = node_status_of(session, run, "agent")
        det_st = node_status_of(session, run, "detector")
        sampler.sample()
        sampler.stop()
        crashes = crashes or nodes.crashed()
        nodes.stop_all()
        report = _deadline_report(cfg, watcher, nodes, flooder, injector, sampler, sim_st, agent_st, det_st, t0, t1,
                                  crashes, stalled)
    finally:
        teardown((flooder, injector, sampler), watcher, (flood_session, session), nodes)
    _write_decisions_csv(watcher, out / "deadlines_decisions.csv")
    return write_report(report, out / "deadlines.json",
                        (lambda: deadline_figures(report, watcher, out)) if figures else None)


def _deadline_report(cfg: dict[str, Any], w: Watcher, nodes: Nodes, flooder: Flooder | None,
                     injector: ChangeInjector | None, sampler: Sampler, sim_st: NodeStatus | None,
                     agent_st: NodeStatus | None, det_st: NodeStatus | None, t0: float, t1: float,
                     crashes: dict[str, int], stalled: bool) -> dict[str, Any]:
    """The numbers of one deadlines run (see the module docstring)."""
    with w.lock:
        dec = list(w.decisions)
        estimates, alphas = list(w.estimates), list(w.alphas)
        states, terminal, decided, dups = w.states, w.terminal, len(w.decided_keys), w.decision_dups
        undecided = [k for k in w.real_keys if (k[0], k[1]) not in w.decided_keys]
    ms = [d[3] for d in dec]
    e2e = [d[5] for d in dec if not math.isnan(d[5])]
    dropped = agent_st.rejected.get("dropped-stale-state", 0) if agent_st else None
    unaccounted = states - decided - dropped - terminal if dropped is not None else None
    # A replay of state k+1 that overtakes the simulator's own k on its way to the agent (the agent's link
    # to the simulator lagging behind the flooder's) makes k an ``old-state``: counted, but not as dropped.
    replays = sum(v for k, v in (flooder.sent.items() if flooder else ()) if k in ("state:duplicate",
                                                                                    "state:out-of-order"))
    overtaken = max(0, (agent_st.rejected.get("old-state", 0) if agent_st else 0) - replays)
    frac, completed, cancelled = sweep_fraction(estimates, alphas, t0, t1)
    duration = t1 - t0
    rejected = {"simulator": rejected_of(sim_st), "detector": rejected_of(det_st), "agent": rejected_of(agent_st)}
    return {
        **cfg,
        "duration_s": round(duration, 2),
        "decisions": len(dec),
        "decisions_per_s": round(len(dec) / duration, 2) if duration > 0 else None,
        "deadline_misses": {
            "agent": agent_st.deadline_misses if agent_st else None,  # decision took longer than the budget
            "simulator": sim_st.deadline_misses if sim_st else None,  # no decision by the next tick
            "simulator_overruns": sim_st.overruns if sim_st else None,  # the simulator itself late for a tick
            "decisions_over_budget_seen": sum(not d[4] for d in dec),
            "e2e_over_period": sum(x > cfg["period_ms"] for x in e2e),
        },
        "decision_ms": stats(ms),
        # α = 1 (what the sweep often picks after a change) is greedy on Q: no search, well under a millisecond
        "decision_ms_searched": stats([d[3] for d in dec if d[7] < 1.0]),
        "decisions_alpha_1": sum(d[7] >= 1.0 for d in dec),
        "e2e_ms": stats(e2e),
        "iterations": stats([d[6] for d in dec]),
        "states": states,
        "terminal_states": terminal,
        "decided_states": decided,
        "duplicate_decisions": dups,
        "dropped_stale_states": dropped,
        # states - decided - dropped - terminal: in [-terminal, overtaken] when every state was decided,
        # dropped or rejected as old (a terminal state needs no decision; it is counted as dropped when the
        # reset state superseded it)
        "unaccounted_states": unaccounted,
        "overtaken_by_replays": overtaken,
        "every_state_accounted": unaccounted is not None and -terminal <= unaccounted <= overtaken,
        "undecided_states": {"n": len(undecided), "first": undecided[:20]},  # (episode, step, arrival s)
        "rejected": rejected,
        "rejected_total": {n: sum(r.values()) for n, r in rejected.items()},
        "flood_sent": {
            "total": flooder.total if flooder else 0,
            "achieved_rate": round(flooder.achieved_rate, 1) if flooder else 0.0,
            "by_kind": dict(sorted(flooder.sent.items())) if flooder else {},
            "errors": dict(flooder.errors) if flooder else {},
        },
        "sweep": {
            "changes_injected": len(injector.injected) if injector else 0,
            "estimates": len(estimates),
            "alpha_selections": len(alphas),
            "completed": completed,
            "cancelled": cancelled,
            "fraction_running": round(frac, 3),
            "fraction_running_sampled": round(sampler.sweep_hits / sampler.sweep_samples, 3)
            if sampler.sweep_samples else None,
            "sweep_ms": stats([a.sweep_ms for _, a in alphas]),
            "alphas": [a.alpha for _, a in alphas],
            "sweep_process_rss_mb_max": round(sampler.sweep_rss_max, 1),
        },
        "rss_mb": {n: sampler.rss(n) for n in ("agent", "simulator", "detector")},
        "rss_series": [[r["t"], r.get("rss_agent"), r.get("rss_simulator"), r.get("rss_detector")]
                       for r in sampler.rows],
        "steal": steal_report(sampler.rows),
        "status_series": [{k: v for k, v in r.items() if not k.startswith("rss_")} for r in sampler.rows],
        "crashes": crashes,
        "stalled": stalled,
        "exit_codes": dict(nodes.exit_codes),
        "exit_summaries": {n: {k: v for k, v in (nodes.exit_summary(n) or {}).items() if k != "returns"}
                           for n in ("agent", "simulator")},
    }


def _write_decisions_csv(w: Watcher | None, path: Path) -> None:
    """One row per decision: time since start, episode, step, decision ms, deadline met, e2e ms, iterations, α."""
    if w is None:
        return
    with w.lock:
        rows = list(w.decisions)
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["t_s", "episode", "step", "decision_ms", "deadline_met", "e2e_ms", "iterations", "alpha"])
        for t, ep, step, ms, met, e2e, it, a in rows:
            wr.writerow([f"{t:.4f}", ep, step, f"{ms:.3f}", int(met), "" if math.isnan(e2e) else f"{e2e:.3f}", it, a])


def deadline_figures(report: dict[str, Any], w: Watcher, out: Path) -> list[str]:
    """Decision-time histogram + CDF with the budget line, e2e latency CDF, RSS over time; returns the paths."""
    plt = pyplot()
    with w.lock:
        dec = list(w.decisions)
    ms = np.array([d[3] for d in dec])
    e2e = np.array([d[5] for d in dec if not math.isnan(d[5])])
    budget, period = report["budget_ms"], report["period_ms"]
    title = (f"CartPole, budget {budget:g} ms, period {period:g} ms, flood {report['flood_rate']:g}/s, "
             f"sweep load {'on' if report['sweep_load'] else 'off'}")
    paths = []
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    if ms.size:
        a1.hist(ms, bins=80, color="tab:blue")
        a1.set_yscale("log")
        xs = np.sort(ms)
        a2.plot(xs, np.arange(1, xs.size + 1) / xs.size, color="tab:blue")
    for a in (a1, a2):
        a.axvline(budget, color="tab:red", ls="--", label=f"budget {budget:g} ms")
        a.set_xlabel("decision time (ms)")
        a.legend()
    a1.set_ylabel("decisions")
    a2.set_ylabel("CDF")
    fig.suptitle(f"Decision time, {ms.size} decisions — {title}", fontsize=9)
    paths.append(save_figure(fig, str(out / "deadlines_decision_ms.png")))

    fig, a = plt.subplots(figsize=(6.5, 4))
    if e2e.size:
        xs = np.sort(e2e)
        a.plot(xs, np.arange(1, xs.size + 1) / xs.size, color="tab:green")
        a.set_xscale("log")
    a.axvline(budget, color="tab:red", ls="--", label=f"budget {budget:g} ms")
    a.axvline(period, color="black", ls=":", label=f"period {period:g} ms (tick)")
    a.set_xlabel("state published → decision received (ms)")
    a.set_ylabel("CDF")
    a.legend()
    a.set_title(f"End-to-end latency — p99 {report['e2e_ms']['p99']} ms", fontsize=9)
    paths.append(save_figure(fig, str(out / "deadlines_e2e_cdf.png")))

    fig, a = plt.subplots(figsize=(8, 4))
    series = report["rss_series"]
    t = [r[0] for r in series]
    for i, name in ((1, "agent"), (2, "simulator"), (3, "detector")):
        a.plot(t, [r[i] for r in series], label=name)
    a.set_xlabel("time since the first decision (s)")
    a.set_ylabel("RSS (MiB)")
    a.set_ylim(bottom=0)
    a.legend()
    a.set_title(f"RSS of the nodes — {title}", fontsize=9)
    paths.append(save_figure(fig, str(out / "deadlines_rss.png")))
    return paths


def measure_burst(burst_s: float = 30.0, interval_ms: float = 2.0, budget_ms: float = 20.0,
                  out: str | Path = "results/daemon", seed: int = 0, run: str = "burst", sample_s: float = 1.0,
                  figures: bool = True, startup_timeout_s: float = 180.0, episode_len: int = 2000) -> dict[str, Any]:
    """States faster than decisions: this process is the simulator and publishes a valid new-step CartPole
    state every ``interval_ms`` for ``burst_s`` seconds to the agent alone. Writes ``OUT/burst.json``.

    Checks the agent decides on the latest state only: decided steps strictly increase, every state is
    decided or counted as dropped (``decided + dropped == published``), the last one is decided.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sys.setswitchinterval(0.0005)
    ep = f"tcp/127.0.0.1:{free_port()}"
    nodes = Nodes("cartpole", run, out / "logs" / run, ep=ep)
    session = open_session(zenoh_config("peer", None, [ep]))  # this process listens, the agent connects
    watcher = Watcher(session, run, "cartpole")
    sampler: Sampler | None = None
    pub_t: list[float] = []
    try:
        watcher.subscribe(("decision",))
        nodes.start("agent", "--budget-ms", str(budget_ms), "--period-ms", str(max(50.0, 2.5 * budget_ms)),
                    "--no-sweep", "--alpha", "0.5", "--iteration-cap", "0", "--seed", str(seed),
                    listen=False)  # it searches the whole budget, so states come faster than decisions
        wait_for_token(session, run, "agent", nodes, startup_timeout_s)
        sampler = Sampler(session, run, nodes, every_s=sample_s, status_of=("agent",))
        sampler.t0 = time.monotonic()
        sampler.sample()
        sampler.start()
        import zenoh

        pub = session.declare_publisher(keys.state(run), congestion_control=zenoh.CongestionControl.BLOCK)
        rng = np.random.default_rng(seed)
        t_start = time.monotonic()
        i = 0
        while time.monotonic() - t_start < burst_s:
            due = t_start + i * interval_ms / 1e3
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            episode, step = divmod(i, episode_len)
            obs = [float(x) for x in rng.normal(0.0, 0.03, 4)]
            pub.put(encode(State(run=run, episode=episode, step=step, env="cartpole", observation=obs,
                                 action=None if step == 0 else int(rng.integers(2)), reward=1.0, terminated=False,
                                 truncated=False, wall_time=time.time())))
            pub_t.append(time.monotonic() - watcher.t_start)
            i += 1
        published = i
        t_end = time.monotonic()
        last = divmod(published - 1, episode_len)
        wait_until(lambda: bool(watcher.decisions) and tuple(watcher.decisions[-1][1:3]) == last, 5.0)
        time.sleep(0.3)
        agent_st = query_status(session, run, "agent", 3.0)
        sampler.sample()
        sampler.stop()
        crashes = nodes.crashed()
        nodes.stop_all()
        pub.undeclare()
    finally:
        if sampler is not None and sampler.is_alive():
            sampler.stop()
        watcher.close()
        try:
            session.close()
        except Exception:
            pass
        nodes.stop_all()
    with watcher.lock:
        dec = list(watcher.decisions)
    g = [d[1] * episode_len + d[2] for d in dec]
    pub_arr = np.array(pub_t)
    lag = [int(np.searchsorted(pub_arr, d[0], side="right")) - 1 - gi for d, gi in zip(dec, g, strict=True)]
    dropped = agent_st.rejected.get("dropped-stale-state", 0) if agent_st else None
    rej = rejected_of(agent_st)
    rows = sampler.rows if sampler else []
    report = {
        "env": "cartpole", "mode": "burst", "budget_ms": budget_ms, "interval_ms": interval_ms, "burst_s": burst_s,
        "seed": seed, "run": run,
        "published": published,
        "publish_rate": round(published / (t_end - t_start), 1),
        "decisions": len(dec),
        "decisions_per_s": round(len(dec) / (t_end - t_start), 1),
        "dropped_stale_states": dropped,
        "rejected": rej,
        "every_state_accounted": dropped is not None and len(dec) + dropped + sum(rej.values()) == published,
        "decisions_strictly_increasing": all(b > a for a, b in zip(g, g[1:], strict=False)),
        "last_state_decided": bool(g) and g[-1] == published - 1,
        # lag: states published after the decided one by the time its decision arrived here
        "lag_states": stats(lag),
        "decision_ms": stats([d[3] for d in dec]),
        "deadline_misses_agent": agent_st.deadline_misses if agent_st else None,
        "rss_mb": {"agent": sampler.rss("agent") if sampler else None},
        "series": [{"t": r["t"], "rss_agent": r.get("rss_agent"), "dropped": r.get("agent_dropped"),
                    "decisions": r.get("agent_decisions")} for r in rows],
        "crashes": crashes,
        "exit_codes": dict(nodes.exit_codes),
    }
    return write_report(report, out / "burst.json", (lambda: burst_figures(report, out)) if figures else None)


def burst_figures(report: dict[str, Any], out: Path) -> list[str]:
    """Drop count and decisions over time (left), the agent's RSS over time (right)."""
    plt = pyplot()
    s = [r for r in report["series"] if r["dropped"] is not None]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    a1.plot([r["t"] for r in s], [r["dropped"] for r in s], label="dropped as superseded")
    a1.plot([r["t"] for r in s], [r["decisions"] for r in s], label="decided")
    a1.set_xlabel("time (s)")
    a1.set_ylabel("states (cumulative)")
    a1.legend()
    r2 = [r for r in report["series"] if r["rss_agent"] is not None]
    a2.plot([r["t"] for r in r2], [r["rss_agent"] for r in r2], color="tab:purple")
    a2.set_ylim(bottom=0)
    a2.set_xlabel("time (s)")
    a2.set_ylabel("agent RSS (MiB)")
    fig.suptitle(f"Burst: a state every {report['interval_ms']:g} ms, budget {report['budget_ms']:g} ms — "
                 f"{report['published']} states, {report['decisions']} decided, "
                 f"{report['dropped_stale_states']} dropped", fontsize=9)
    return [save_figure(fig, str(out / "burst.png"))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=int, default=10_000, help="run until this many decisions (default 10000)")
    ap.add_argument("--soak-s", type=float, default=0.0, help="and for at least this many seconds")
    ap.add_argument("--budget-ms", type=float, default=20.0)
    ap.add_argument("--period-ms", type=float, default=50.0)
    ap.add_argument("--flood-rate", type=float, default=None,
                    help="extra messages/s on the agent's keys (default 10x the state rate: 200/s at 50 ms)")
    ap.add_argument("--no-flood", action="store_true")
    ap.add_argument("--no-sweep-load", action="store_true", help="inject no changes (no α sweeps)")
    ap.add_argument("--burst", action="store_true", help="the burst mode: states every --burst-interval-ms")
    ap.add_argument("--burst-s", type=float, default=30.0)
    ap.add_argument("--burst-interval-ms", type=float, default=2.0)
    ap.add_argument("--sample-s", type=float, default=2.0, help="RSS / status sampling interval")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/daemon")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--json", action="store_true", help="print one JSON line (the report without time series)")
    ap.add_argument("--rt-priority", type=int, metavar="N",
                    help="run the nodes under SCHED_FIFO N (the simulator N+1; needs root or CAP_SYS_NICE)")
    args = ap.parse_args(argv)
    exit_on_sigterm()
    say = None if args.json else (lambda s: print(f"  {s}", file=sys.stderr, flush=True))
    if args.burst:
        r = measure_burst(args.burst_s, args.burst_interval_ms, args.budget_ms, args.out, args.seed,
                          sample_s=min(args.sample_s, 1.0), figures=not args.no_figures)
        if args.json:
            print(json.dumps(brief(r)))
        else:
            print(f"burst: {r['published']} states in {r['burst_s']:g} s, {r['decisions']} decided, "
                  f"{r['dropped_stale_states']} dropped as superseded; accounted {r['every_state_accounted']}, "
                  f"increasing {r['decisions_strictly_increasing']}, last decided {r['last_state_decided']}; "
                  f"lag p50/p99/max {r['lag_states']['p50']}/{r['lag_states']['p99']}/{r['lag_states']['max']} "
                  f"states; agent RSS {r['rss_mb']['agent']} MiB -> {args.out}/burst.json")
        return 0 if not r["crashes"] else 1
    rate = args.flood_rate if args.flood_rate is not None else 10 * 1000.0 / args.period_ms
    r = measure(args.decisions, args.budget_ms, args.period_ms, rate, not args.no_flood, not args.no_sweep_load,
                args.soak_s, args.out, args.seed, figures=not args.no_figures, sample_s=args.sample_s, progress=say,
                rt_priority=args.rt_priority)
    if args.json:
        print(json.dumps(brief(r)))
    else:
        dm, e2e, sw = r["decision_ms"], r["e2e_ms"], r["sweep"]
        print(f"{r['decisions']} decisions in {r['duration_s']:.0f} s; misses: agent {r['deadline_misses']['agent']}, "
              f"simulator {r['deadline_misses']['simulator']}; decision ms p50/p99/max {dm['p50']}/{dm['p99']}/"
              f"{dm['max']}; e2e ms p50/p99/max {e2e['p50']}/{e2e['p99']}/{e2e['max']}")
        print(f"states {r['states']} (terminal {r['terminal_states']}), dropped as superseded "
              f"{r['dropped_stale_states']}, accounted {r['every_state_accounted']}; rejected {r['rejected_total']}")
        print(f"flood: {r['flood_sent']['total']} messages ({r['flood_sent']['achieved_rate']}/s); sweeps: "
              f"{sw['changes_injected']} changes, {sw['alpha_selections']} α, running {sw['fraction_running']:.0%} "
              f"(sampled {sw['fraction_running_sampled']}); RSS agent {r['rss_mb']['agent']} MiB; "
              f"crashes {r['crashes'] or 0} -> {args.out}/deadlines.json")
    return 0 if not r["crashes"] and not r["stalled"] else 1


if __name__ == "__main__":
    sys.exit(main())
