"""``pamcts demo``: the three nodes as separate processes on an embedded Zenoh topology.

No router and no Docker: the simulator listens on a free 127.0.0.1 port, the detector and the agent
connect to it as peers, and this process joins as a fourth peer to watch and to inject a change.
All children are stopped with SIGTERM (then SIGKILL) when the demo ends or is interrupted.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from typing import Any

from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, Decision, ParamEstimate, State, TrueParams
from schemas.transport import open_session, zenoh_config
from schemas.wire import WireError, decode, encode

DEFAULT_CHANGE = {"cartpole": {"gravity": "20"}, "frozenlake": {"p": "19/30"}, "cliffwalking": {"p": "0.2"}}


def free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _spawn(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "agent.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def stop_children(children: list[subprocess.Popen], timeout_s: float = 3.0) -> None:
    """SIGTERM every child, wait, SIGKILL what is left: no orphans."""
    for c in children:
        if c.poll() is None:
            c.send_signal(signal.SIGTERM)
    end = time.monotonic() + timeout_s
    for c in children:
        try:
            c.wait(max(0.05, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()


def demo(env: str = "frozenlake", seconds: float = 20.0, change_at_s: float = 6.0, period_ms: float = 50.0,
         budget_ms: float = 20.0, run: str = "demo", change: dict[str, str] | None = None) -> dict[str, Any]:
    """Run the demo; prints what happens and returns a summary."""
    change = change or DEFAULT_CHANGE[env]
    ep = f"tcp/127.0.0.1:{free_port()}"
    common = ["--env", env, "--run", run]
    children: list[subprocess.Popen] = []
    stats: Counter[str] = Counter()
    returns: list[float] = []
    lock = threading.Lock()
    ep_return = [0.0]

    def on(kind: str, cls: Any, fn: Any) -> Any:
        def cb(sample: Any) -> None:
            try:
                msg = decode(cls, sample.payload.to_bytes())
            except WireError:
                return
            with lock:
                fn(msg)
        return cb

    def on_state(s: State) -> None:
        ep_return[0] += s.reward
        if s.terminated or s.truncated:
            returns.append(ep_return[0])
            print(f"  episode {s.episode} ended at step {s.step}: return {ep_return[0]:g}")
            ep_return[0] = 0.0

    def on_decision(d: Decision) -> None:
        stats["decisions"] += 1
        stats["late"] += not d.deadline_met
        if stats["decisions"] % 50 == 1:
            g = ", ".join("-" if x is None else f"{x:.3f}" for x in d.g_values)
            print(f"  decision ep {d.episode} step {d.step}: action {d.action} α={d.alpha:g} Ḡ=[{g}] "
                  f"{d.iterations} iterations in {d.decision_ms:.1f} ms")

    print(f"pamcts demo: {env}, simulator period {period_ms:g} ms, agent budget {budget_ms:g} ms, peers on {ep}")
    session = None
    try:
        children.append(_spawn(["simulator", *common, "--listen", ep, "--period-ms", str(period_ms),
                                "--agent-budget-ms", str(budget_ms)]))
        time.sleep(1.0)
        sigma = {"cartpole": "gravity=0.5", "frozenlake": "p=0.02", "cliffwalking": "p=0.02"}[env]
        children.append(_spawn(["detector", *common, "--connect", ep, "--sigma", sigma]))
        children.append(_spawn(["agent", *common, "--connect", ep, "--budget-ms", str(budget_ms),
                                "--period-ms", str(period_ms), "-v"]))
        session = open_session(zenoh_config("peer", [ep], None))
        session.declare_subscriber(keys.state(run), on("state", State, on_state))
        session.declare_subscriber(keys.decision(run), on("decision", Decision, on_decision))
        session.declare_subscriber(keys.true_params(run), on("params", TrueParams, lambda m: print(
            f"* simulator: true params v{m.version}: {m.params}")))
        session.declare_subscriber(keys.estimate(run), on("estimate", ParamEstimate, lambda m: print(
            f"* detector: estimate #{m.seq} ({m.source}): {m.params}")))
        session.declare_subscriber(keys.alpha(run), on("alpha", AlphaSelected, lambda m: print(
            f"* agent: α sweep for v{m.params_version} done in {m.sweep_ms:.0f} ms -> α = {m.alpha} "
            f"(scores {', '.join(f'{a}: {s:.2f}' for a, s in m.scores.items())})")))
        start = time.monotonic()
        injected = False
        while time.monotonic() - start < seconds:
            if any(c.poll() is not None for c in children):
                raise RuntimeError("a node exited early: " + "; ".join(
                    (c.stderr.read() or "").strip()[-300:] for c in children if c.poll() is not None))
            if not injected and time.monotonic() - start >= change_at_s:
                print(f"* injecting change {change}")
                session.put(keys.change(run), encode(ChangeCommand(run=run, env=env, set=change, seq=1)))
                injected = True
            time.sleep(0.1)
    finally:
        if session is not None:
            session.close()
        stop_children(children)
    summary = {"env": env, "decisions": stats["decisions"], "late_decisions": stats["late"],
               "episodes": len(returns), "returns": returns}
    print(f"done: {summary['decisions']} decisions ({summary['late_decisions']} over budget), "
          f"{len(returns)} episodes, mean return {sum(returns) / max(1, len(returns)):.3f}")
    return summary
