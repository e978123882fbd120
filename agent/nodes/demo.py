"""``pamcts demo``: the three nodes as spawned processes on an embedded Zenoh topology.

No Docker: ``--topology peer`` — the simulator listens on a free 127.0.0.1 port and the detector and
agent connect to it as peers; ``--topology router`` — a ``pamcts router`` process listens and every
node connects to it in client mode (the docker-compose topology). This process joins as one more
peer to watch and to inject a change at one third of the duration. With ``drift`` the world drifts
instead (``pamcts simulator --drift ... --drift-persist``), the detector tracks it (``--detect drift``)
and the agent sweeps α again once the params moved 0.1. With ``nsgym`` the world is NS-Gym's own env of
that scenario (``pamcts simulator --nsgym``), tracked the same way. All children get SIGTERM
(then SIGKILL) when the demo ends or is interrupted.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.nodes.episodes import EpisodeTally
from agent.nodes.harness import free_port, spawn_cli, stop_children, wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, Decision, ParamEstimate, State, TrueParams
from schemas.wire import WireError, decode, encode

#: How long the demo waits after its duration for the α of the change it injected.
SWEEP_WAIT_S = 120.0


class _Watch:
    """What the demo's own peer sees: decisions, states, changes, α events (thread-safe)."""

    def __init__(self, quiet: bool) -> None:
        self.lock = threading.Lock()
        self.quiet = quiet
        self.decision_ms: list[float] = []
        self.e2e_ms: list[float] = []
        self.state_time: dict[tuple[int, int], float] = {}
        self.returns: list[float] = []
        self.ep_return = 0.0
        self.alphas: list[AlphaSelected] = []
        self.alpha_seen: list[float] = []
        self.states = 0
        self.change_time: float | None = None
        self.alpha_time: float | None = None
        self.tally = EpisodeTally()
        self.episodes: list[dict[str, Any]] = []  # every episode seen: steps, return, end, versions
        self._current: dict[str, Any] | None = None

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, flush=True)

    def state(self, s: State) -> None:
        self.states += 1
        self.state_time[(s.episode, s.step)] = s.wall_time
        self.ep_return += s.reward
        cur = self._current
        if cur is None or cur["episode"] != s.episode:
            cur = self._current = {"episode": s.episode, "steps": s.step, "return": 0.0, "first_version":
                                   s.params_version, "version": s.params_version, "ended": None,
                                   "started_after_change": self.change_time is not None, "late": 0}
            self.episodes.append(cur)
        cur.update(steps=s.step, version=s.params_version, late=cur["late"] + s.late, **{"return": self.ep_return})
        ended = self.tally.observe(s)
        if s.terminated or s.truncated:
            cur["ended"] = "terminated" if s.terminated else "truncated"
            self.returns.append(self.ep_return)
            self.say(f"  episode {s.episode} ended at step {s.step}: return {self.ep_return:g}")
            if ended is not None:
                self.say(f"  returns {self.tally.line(ended[0])}")
            self.ep_return = 0.0

    def decision(self, d: Decision) -> None:
        now = time.time()
        self.decision_ms.append(d.decision_ms)
        sent = self.state_time.pop((d.episode, d.step), None)
        if sent is not None:
            self.e2e_ms.append((now - sent) * 1e3)
        if not self.alpha_seen or self.alpha_seen[-1] != d.alpha:
            self.alpha_seen.append(d.alpha)
        self.tally.decided(d.alpha, d.iterations)
        if len(self.decision_ms) % 100 == 1:
            g = ", ".join("-" if x is None else f"{x:.2f}" for x in d.g_values)
            self.say(f"  decision ep {d.episode} step {d.step}: action {d.action} α={d.alpha:g} Ḡ=[{g}] "
                     f"{d.iterations} iterations in {d.decision_ms:.1f} ms (model v{d.params_version})")

    def alpha(self, a: AlphaSelected) -> None:
        self.alphas.append(a)
        self.alpha_time = time.monotonic()
        scores = ", ".join(f"{k}: {v:.2f}" for k, v in a.scores.items())
        if not a.scores:
            self.say(f"* agent: v{a.params_version} planned with α = {a.alpha} (no sweep)")
        else:
            self.say(f"* agent: α sweep for v{a.params_version} done in {a.sweep_ms:.0f} ms -> α = {a.alpha} "
                     f"({scores})")


def _check_children(children: list[subprocess.Popen]) -> None:
    """RuntimeError with the tail of their stderr when a node has exited."""
    if any(c.poll() is not None for c in children):
        raise RuntimeError("a node exited early: " + "; ".join(
            (c.stderr.read() or "").strip()[-400:] for c in children if c.poll() is not None))


def _await_alpha(w: _Watch, children: list[subprocess.Popen]) -> None:
    """After the run's duration, wait (at most ``SWEEP_WAIT_S``) for the α sweep of the injected change, so
    that the summary shows the change through to its α (LunarLander's sweep, on Box2D, takes several seconds)."""
    if w.change_time is None or (w.alpha_time is not None and w.alpha_time > w.change_time):
        return
    w.say(f"* waiting (up to {SWEEP_WAIT_S:.0f} s) for the α sweep of the change")
    end = time.monotonic() + SWEEP_WAIT_S
    while time.monotonic() < end and (w.alpha_time is None or w.alpha_time < w.change_time):
        _check_children(children)
        time.sleep(0.05)


def start_dashboard(run: str, net: list[str], port: int) -> tuple[subprocess.Popen, str]:
    """A ``pamcts dashboard`` child on ``port`` (0: a free one) and its URL, once it listens."""
    from agent.errors import StartupError

    child = spawn_cli(["dashboard", "--run", run, *net, "--port", str(port), "-q"])
    line = child.stdout.readline()  # its first line is the URL; nothing comes when it cannot start
    url = re.search(r"http://\S+", line)
    if url is None:
        stop_children([child])
        why = (child.stderr.read() or line).strip()[-400:]
        raise StartupError(f"--dashboard-port: the dashboard did not start: {why}")
    return child, url.group(0)


def demo(env: str = "cartpole", duration_s: float = 30.0, run: str = "demo", listen: list[str] | None = None,
         topology: str = "peer", period_ms: float = 50.0, budget_ms: float = 20.0, alpha: float | None = None,
         change: dict[str, str] | None = None, json_summary: bool = False, record: str | None = None,
         record_schemas: dict[str, dict] | None = None, dashboard: bool = False,
         dashboard_port: int = 8080, drift: list[str] | None = None, rt_priority: int | None = None,
         nsgym: str | None = None) -> dict[str, Any]:
    """Run the demo; prints what happens (unless ``json_summary``) and returns the summary.

    ``alpha``: the agent's starting α (None: the agent's own start-up choice). ``record``: an MCAP file
    the demo's own peer records the run to (:class:`~agent.nodes.recording.Recorder`). With
    ``dashboard`` a ``pamcts dashboard`` child serves the live page on ``dashboard_port``. ``drift``:
    the simulator's ``--drift`` rules (a drifting world instead of one change). ``rt_priority``: the
    simulator and the agent run under ``SCHED_FIFO`` at it (None or 0: the normal policy). ``nsgym``: a
    scenario of :data:`agent.worlds.nsgym.SCENARIOS` run as the world (its env replaces ``env``).
    """
    from agent.envs import get as get_env

    starts: list[str] = []  # the --set values the detector and the agent start from
    if nsgym is not None:
        from agent.worlds.nsgym import scenario

        if drift:
            raise ParamError("drift", f"the NS-Gym scenario {nsgym!r} drifts by NS-Gym's own schedulers")
        sc = scenario(nsgym)
        env = sc.env
        starts = [x for k, v in sc.sets.items() for x in ("--set", f"{k}={v}")]
    spec = get_env(env)
    if dashboard and not 0 <= dashboard_port <= 65535:
        raise ParamError("--dashboard-port", f"{dashboard_port}; accepted: 0 to 65535 (0: a free port)")
    if not spec.plannable_from_wire:
        raise ParamError("env", f"the daemon cannot plan {env} from the wire observation (its spec has no "
                                "decode_observation or decode_snapshot)")
    change = change if nsgym else change or dict(spec.example_change)
    if drift:
        from agent.worlds.drift import parse_drift

        parse_drift(spec, drift)  # a bad rule is a ParamError here, before any process starts
    drifts = bool(drift or nsgym)
    if not change and not drifts:
        raise ParamError("change", f"{env}'s spec gives no example_change; pass the change to inject")
    sigma = [x for k, v in spec.estimation.example_sigma.items() for x in ("--sigma", f"{k}={v}")]
    drifting = [x for d in drift or [] for x in ("--drift", d)] + (["--drift-persist"] if drift else [])
    if drift:
        sigma = ["--detect", "drift", "--drift-episodes", "continue"]
    if nsgym:  # NS-Gym's env starts every episode from its initial params
        drifting, sigma = ["--nsgym", nsgym], ["--detect", "drift", "--drift-episodes", "restart"]
    resweep = ["--resweep-move", "0.1"] if drifts else []  # for sweeps slower than the estimates (docs/drift.md)
    ep = f"tcp/127.0.0.1:{free_port()}"
    w = _Watch(quiet=json_summary)
    children: list[subprocess.Popen] = []
    common = ["--env", env, "--run", run]
    extra_listen = [x for e in (listen or []) for x in ("--listen", e)]
    if topology == "router":
        node_net = ["--mode", "client", "--connect", ep]
        sim_net = node_net
        watch_cfg = zenoh_config("client", [ep], None)
    else:
        node_net = ["--connect", ep]
        sim_net = ["--listen", ep, *extra_listen]
        watch_cfg = zenoh_config("peer", [ep], None)
    w.say(f"pamcts demo: {env}, {topology} topology on {ep}, simulator period {period_ms:g} ms, "
          + (f"agent budget {budget_ms:g} ms, NS-Gym world {nsgym}" if nsgym else
             f"agent budget {budget_ms:g} ms, drift {' '.join(drift)}" if drift else
             f"agent budget {budget_ms:g} ms, change {change} at {duration_s / 3:.0f} s"))
    session = recorder = None
    summary: dict[str, Any] = {}
    try:
        if topology == "router":
            children.append(spawn_cli(["router", "--listen", ep, *extra_listen]))
            wait_for_port(ep)
        rt = ["--rt-priority", str(rt_priority)] if rt_priority else []
        children.append(spawn_cli(["simulator", *common, *sim_net, "--period-ms", str(period_ms),
                                "--agent-budget-ms", str(budget_ms), "--wait-for-agent", "60", *drifting, *rt]))
        if topology == "peer":
            wait_for_port(ep)
        children.append(spawn_cli(["detector", *common, *node_net, *starts, *sigma]))
        children.append(spawn_cli(["agent", *common, *node_net, *starts, "--budget-ms", str(budget_ms), "--period-ms",
                                str(period_ms), *(["--alpha", str(alpha)] if alpha is not None else []), *resweep,
                                *rt]))
        if dashboard:
            child, url = start_dashboard(run, node_net, dashboard_port)
            children.append(child)
            print(f"dashboard: {url}", file=sys.stderr if json_summary else sys.stdout, flush=True)
        session = open_session(watch_cfg)
        if record:
            from agent.nodes.recording import Recorder

            recorder = Recorder(session, run, record, schemas=record_schemas, env=env)

        def sub(key: str, cls: Any, fn: Any) -> None:
            def cb(sample: Any) -> None:
                try:
                    msg = decode(cls, sample.payload.to_bytes())
                except WireError:
                    return
                with w.lock:
                    fn(msg)
            session.declare_subscriber(key, cb)

        def changed() -> None:
            w.say(f"* injecting change {change}")
            session.put(keys.change(run), encode(ChangeCommand(run=run, env=env, set=change, seq=1)))
            with w.lock:
                w.change_time = time.monotonic()
                if w._current is not None:
                    w._current["in_progress_at_change"] = True

        sub(keys.state(run), State, w.state)
        sub(keys.decision(run), Decision, w.decision)
        sub(keys.alpha(run), AlphaSelected, w.alpha)
        every = 20 if drifts else 1  # a drifting world publishes params and estimates every step
        seen = {"true": 0, "estimate": 0}

        def shown(kind: str) -> bool:
            seen[kind] += 1
            return (seen[kind] - 1) % every == 0

        sub(keys.true_params(run), TrueParams, lambda m: shown("true") and w.say(
            f"* simulator: true params v{m.version}: {m.params}"))
        sub(keys.estimate(run), ParamEstimate, lambda m: shown("estimate") and w.say(
            f"* detector: estimate #{m.seq} ({m.source}): {m.params}"))
        while not w.states:  # the simulator starts its clock when the agent is up
            _check_children(children)
            time.sleep(0.05)
        start = time.monotonic()
        while time.monotonic() - start < duration_s:
            _check_children(children)
            if not drifts and w.change_time is None and time.monotonic() - start >= duration_s / 3:
                changed()
            time.sleep(0.05)
        _await_alpha(w, children)
        statuses = {n: query_status(session, run, n) for n in ("simulator", "detector", "agent")}
        with w.lock:
            sim = statuses["simulator"]
            agent = statuses["agent"]
            rejected = {n: {k: v for k, v in (st.rejected if st else {}).items() if k != "dropped-stale-state"}
                        for n, st in statuses.items()}
            summary = {
                "env": env, "topology": topology, "duration_s": duration_s,
                "decisions": len(w.decision_ms), "states": w.states,
                "deadline_misses": sim.deadline_misses if sim else None,
                "changes_applied": sim.params_version if sim else None,
                "alpha_selections": len(w.alphas),
                "alpha_before": w.alpha_seen[0] if w.alpha_seen else None,
                "alpha_after": agent.alpha if agent else None,
                "alpha_selected": [{"alpha": a.alpha, "params_version": a.params_version, "sweep_ms": a.sweep_ms}
                                   for a in w.alphas],
                "change_to_alpha_s": (w.alpha_time - w.change_time) if w.alpha_time and w.change_time else None,
                "episodes": len(w.returns), "episode_returns": w.returns,
                "returns_by_version": w.tally.summary(),
                "agent_returns_by_version": agent.model_dump(mode="json")["returns_by_version"] if agent else None,
                "episode_log": w.episodes,
                "decision_ms_p50": float(np.percentile(w.decision_ms, 50)) if w.decision_ms else None,
                "decision_ms_p99": float(np.percentile(w.decision_ms, 99)) if w.decision_ms else None,
                "e2e_ms_p99": float(np.percentile(w.e2e_ms, 99)) if w.e2e_ms else None,
                "rejected_messages": sum(sum(r.values()) for r in rejected.values()),
                "rejected_by_node": rejected,
                "dropped_states": agent.rejected.get("dropped-stale-state", 0) if agent else None,
            }
    finally:
        if recorder is not None:
            summary["recorded"] = recorder.close()["messages"]
        if session is not None:
            session.close()
        stop_children(children)
    if json_summary:
        print(json.dumps(summary))
    else:
        print(f"done: {summary.get('decisions')} decisions, {summary.get('deadline_misses')} deadline misses, "
              f"{summary.get('episodes')} episodes (returns {summary.get('episode_returns')}), α "
              f"{summary.get('alpha_before')} -> {summary.get('alpha_after')}, "
              f"decision p99 {summary.get('decision_ms_p99'):.1f} ms, "
              f"state→decision p99 {summary.get('e2e_ms_p99'):.1f} ms")
        for version in w.tally.versions:
            if w.tally.versions[version].returns:
                print(f"  returns {w.tally.line(version)}")
        if record:
            print(f"recorded {summary.get('recorded')} messages to {record} (pamcts report {record})")
    return summary
