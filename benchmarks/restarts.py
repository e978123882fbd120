"""kill -9 each node in turn during a run, restart it, and time the recovery.

Run: ``.venv/bin/python benchmarks/restarts.py [--env frozenlake] [--json]``. For each node: the
time from the restarted process's liveliness token to the next decision applied by the world, and
what it recovered (the agent: the estimate of a change injected while it was down; the detector:
the true params in force; the simulator: a new episode).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from typing import Any

from agent.nodes.harness import free_port, wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import ChangeCommand, Decision, NodeStatus, State
from schemas.wire import decode, encode


class Run:
    def __init__(self, env: str, run: str) -> None:
        self.env, self.run = env, run
        self.ep = f"tcp/127.0.0.1:{free_port()}"
        self.procs: dict[str, subprocess.Popen] = {}
        self.decisions: list[tuple[float, Decision]] = []
        self.states: list[tuple[float, State]] = []
        self.alive: dict[str, list[tuple[float, bool]]] = {}

    def start(self, node: str) -> None:
        net = ["--listen", self.ep] if node == "simulator" else ["--connect", self.ep]
        extra = {"simulator": ["--sim-mode", "realtime", "--period-ms", "50"], "detector": ["--sigma", "p=0.0"],
                 "agent": ["--budget-ms", "20", "--period-ms", "50"]}[node]
        self.procs[node] = subprocess.Popen([sys.executable, "-m", "agent.cli", node, "--env", self.env, "--run",
                                             self.run, *net, *extra], stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL)

    def kill9(self, node: str) -> None:
        p = self.procs.pop(node)
        p.send_signal(signal.SIGKILL)
        p.wait()

    def stop_all(self) -> None:
        for p in self.procs.values():
            p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()


def wait(pred: Any, timeout: float) -> float | None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return time.monotonic()
        time.sleep(0.01)
    return None


def measure(env: str = "frozenlake", run: str = "restart") -> dict[str, Any]:
    r = Run(env, run)
    out: dict[str, Any] = {"env": env}
    r.start("simulator")
    wait_for_port(r.ep)
    r.start("detector")
    r.start("agent")
    w = open_session(zenoh_config("peer", [r.ep], None))
    try:
        w.declare_subscriber(keys.decision(run), lambda s: r.decisions.append(
            (time.monotonic(), decode(Decision, s.payload.to_bytes()))))
        w.declare_subscriber(keys.state(run), lambda s: r.states.append(
            (time.monotonic(), decode(State, s.payload.to_bytes()))))

        def on_alive(s: Any) -> None:
            node = str(s.key_expr).rsplit("/", 1)[-1]
            r.alive.setdefault(node, []).append((time.monotonic(), str(s.kind).endswith("PUT")))

        w.liveliness().declare_subscriber(f"pamcts/{run}/alive/*", on_alive, history=True)
        assert wait(lambda: len(r.decisions) > 20, 90), "decisions never started"

        def status(node: str) -> NodeStatus | None:
            return query_status(w, run, node)

        # 1. the agent: killed, a change injected while it is down, restarted
        t_kill = time.monotonic()
        r.kill9("agent")
        gone = wait(lambda: r.alive.get("agent", [(0, True)])[-1][1] is False, 10)
        w.put(keys.change(run), encode(ChangeCommand(run=run, env=env, set={"p": "0.8"}, seq=1)))
        time.sleep(1.0)
        det = status("detector")
        n_before = len(r.decisions)
        r.start("agent")
        up = wait(lambda: r.alive["agent"][-1][1] is True, 90)
        first = wait(lambda: len(r.decisions) > n_before, 30)
        ag = status("agent")
        out["agent"] = {"kill_to_liveliness_delete_s": None if gone is None else round(gone - t_kill, 3),
                        "ready_to_first_decision_s": round(first - up, 3) if first and up else None,
                        "recovered_estimate": ag is not None and det is not None
                        and ag.params_version == det.params_version and det.params_version > 0,
                        "params": ag.params if ag else None}
        # 2. the detector: killed and restarted; it recovers the true params from the simulator
        seq_before = status("detector").params_version
        r.kill9("detector")
        t_kill = time.monotonic()
        r.start("detector")
        up = wait(lambda: r.alive["detector"][-1][1] is True and r.alive["detector"][-1][0] > t_kill, 60)
        got = wait(lambda: (status("agent") or NodeStatus(run=run, node="agent")).params_version > seq_before, 20)
        out["detector"] = {"ready_to_agent_updated_s": round(got - up, 3) if got and up else None}
        # 3. the simulator: killed and restarted on the same endpoint; a new episode starts
        r.kill9("simulator")
        t_kill = time.monotonic()
        time.sleep(0.5)
        n_before = len(r.decisions)
        t_start = time.monotonic()
        r.start("simulator")
        wait_for_port(r.ep)
        up = wait(lambda: r.alive.get("simulator", [(0, False)])[-1][1] is True
                  and r.alive["simulator"][-1][0] > t_kill, 60)
        first = wait(lambda: any(t > (up or 0) for t, _ in r.decisions[n_before:]), 30)
        # a state the killed simulator sent can still arrive just after the kill: count from the new one's start
        new_ep = [s for t, s in r.states if t > t_start]
        out["simulator"] = {"ready_to_first_decision_s": round(first - up, 3) if first and up else None,
                            "new_episode": bool(new_ep) and new_ep[0].episode == 0,
                            "first_state_seen": [new_ep[0].episode, new_ep[0].step] if new_ep else None}
    finally:
        w.close()
        r.stop_all()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="frozenlake")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = measure(args.env)
    print(json.dumps(res) if args.json else json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
