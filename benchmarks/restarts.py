"""kill -9 each node in turn during a run, restart it, and time the recovery.

Run: ``.venv/bin/python benchmarks/restarts.py [--env frozenlake] [--json]``. For each node: the
time from the restarted process's liveliness token to the next decision applied by the world, and
what it recovered (the agent: the estimate of a change injected while it was down; the detector:
the true params in force; the simulator: a new episode).

``--cycles N`` instead runs N rounds with ``--state-dir`` (the simulator and the agent keep what they were given
across a restart): in each round, for each node, an operator change is injected and seen by every node, the node
is killed with SIGKILL and restarted, and the params every node holds afterwards are checked against the change
(a node back on other params lost it); the agent runs with ``--alpha auto``, and an α sweep after its restart for
params it had an α for counts as a re-sweep. ``--out DIR`` writes ``DIR/restart_cycles.json``.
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
    def __init__(self, env: str, run: str, state_dir: str | None = None, sweep: bool = False) -> None:
        self.env, self.run, self.state_dir, self.sweep = env, run, state_dir, sweep
        self.ep = f"tcp/127.0.0.1:{free_port()}"
        self.procs: dict[str, subprocess.Popen] = {}
        self.decisions: list[tuple[float, Decision]] = []
        self.states: list[tuple[float, State]] = []
        self.alive: dict[str, list[tuple[float, bool]]] = {}

    def start(self, node: str) -> None:
        net = ["--listen", self.ep] if node == "simulator" else ["--connect", self.ep]
        extra = {"simulator": ["--sim-mode", "realtime", "--period-ms", "50"], "detector": ["--sigma", "p=0.0"],
                 "agent": ["--budget-ms", "20", "--period-ms", "50"]}[node]
        if self.state_dir is not None and node != "detector":  # the detector takes the params up from the simulator
            extra = [*extra, "--state-dir", self.state_dir]
        if self.sweep and node == "agent":
            extra = [*extra, "--alpha", "auto"]
        self.procs[node] = subprocess.Popen([sys.executable, "-m", "agent.cli", node, "--env", self.env, "--run",
                                             self.run, *net, *extra], stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL)

    def launch(self) -> Any:
        """Start the three nodes and a watching session that records decisions, states and liveliness changes."""
        self.start("simulator")
        wait_for_port(self.ep)
        self.start("detector")
        self.start("agent")
        w = open_session(zenoh_config("peer", [self.ep], None))
        w.declare_subscriber(keys.decision(self.run), lambda s: self.decisions.append(
            (time.monotonic(), decode(Decision, s.payload.to_bytes()))))
        w.declare_subscriber(keys.state(self.run), lambda s: self.states.append(
            (time.monotonic(), decode(State, s.payload.to_bytes()))))
        w.liveliness().declare_subscriber(f"pamcts/{self.run}/alive/*", self._on_alive, history=True)
        return w

    def _on_alive(self, s: Any) -> None:
        self.alive.setdefault(str(s.key_expr).rsplit("/", 1)[-1], []).append(
            (time.monotonic(), str(s.kind).endswith("PUT")))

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
    w = r.launch()
    try:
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
        seq_before = status("detector").estimate_seq or 0
        r.kill9("detector")
        t_kill = time.monotonic()
        r.start("detector")
        up = wait(lambda: r.alive["detector"][-1][1] is True and r.alive["detector"][-1][0] > t_kill, 60)
        got = wait(lambda: ((status("agent") or NodeStatus(run=run, node="agent")).estimate_seq or 0) > seq_before, 20)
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


def _slip(st: NodeStatus | None) -> float | None:
    """The FrozenLake slip probability p a node's status holds (None: no status or params)."""
    return None if st is None or not st.params else float(st.params["slip"][0])


NODES = ("simulator", "detector", "agent")


class Cycles:
    """A FrozenLake run with ``--state-dir``, its nodes changed, killed and restarted one at a time."""

    def __init__(self, state_dir: str | None, run: str) -> None:
        from schemas.messages import AlphaSelected

        self.r, self.run = Run("frozenlake", run, state_dir, sweep=True), run
        self.w = self.r.launch()
        self.alphas: list[tuple[float, Any]] = []
        self.w.declare_subscriber(keys.alpha(run), lambda s: self.alphas.append(
            (time.monotonic(), decode(AlphaSelected, s.payload.to_bytes()))))

    def holding(self) -> dict[str, float | None]:
        """The p each node holds now."""
        return {k: _slip(query_status(self.w, self.run, k)) for k in NODES}

    def change(self, seq: int, p: float) -> bool:
        """Inject p (change ``seq``); whether every node holds it and the agent has swept α for it."""
        t_put = time.monotonic()
        self.w.put(keys.change(self.run), encode(ChangeCommand(run=self.run, env="frozenlake", set={"p": str(p)},
                                                               seq=seq)))
        seen = wait(lambda: all(v == p for v in self.holding().values()), 30)
        swept = wait(lambda: any(t > t_put for t, _ in self.alphas), 30)
        return seen is not None and swept is not None

    def restart(self, node: str) -> tuple[float, float | None, float | None]:
        """SIGKILL ``node`` and start it again: (the kill's time, seconds from the new process's start to its
        liveliness and from there to the next decision the world applied; None: it did not come)."""
        t_kill = time.monotonic()
        self.r.kill9(node)
        time.sleep(0.3)
        n_before = len(self.r.decisions)
        t_start = time.monotonic()
        self.r.start(node)
        if node == "simulator":
            wait_for_port(self.r.ep)
        up = wait(lambda: self.r.alive.get(node, [(0, False)])[-1][1] is True and self.r.alive[node][-1][0] > t_kill,
                  60)
        if up is None:
            return t_kill, None, None
        first = wait(lambda: any(t > up for t, _ in self.r.decisions[n_before:]), 30)
        return t_kill, round(up - t_start, 3), None if first is None else round(first - up, 3)

    def close(self) -> None:
        self.w.close()
        self.r.stop_all()


def cycles(n: int, run: str = "cycles", keep: bool = True) -> dict[str, Any]:
    """``n`` rounds of change, SIGKILL and restart for each node of a FrozenLake run with ``--state-dir`` (``keep``;
    else without, the agent still with ``--alpha auto``): changes lost and α re-sweeps, and the restart-to-decision
    times."""
    import tempfile

    out: dict[str, Any] = {"env": "frozenlake", "cycles": n, "state_dir": keep, "lost": dict.fromkeys(NODES, 0),
                           "resweeps": 0, "start_to_ready_s": {k: [] for k in NODES},
                           "ready_to_first_decision_s": {k: [] for k in NODES}, "failures": []}
    with tempfile.TemporaryDirectory() as state:
        c = Cycles(state if keep else None, run)
        try:
            assert wait(lambda: len(c.r.decisions) > 20, 120), "decisions never started"
            seq = 0
            for i in range(n):
                for node in NODES:
                    seq += 1
                    p = round(0.5 + 0.04 * (seq % 10), 2)
                    if not c.change(seq, p):
                        out["failures"].append(f"round {i} {node}: change {seq} (p={p}) not taken up: {c.holding()}")
                        continue
                    t_kill, started, ready = c.restart(node)
                    for key, v in (("start_to_ready_s", started), ("ready_to_first_decision_s", ready)):
                        if v is not None:
                            out[key][node].append(v)
                    if wait(lambda p=p: all(v == p for v in c.holding().values()), 10) is None:
                        out["lost"][node] += 1
                        out["failures"].append(f"round {i} {node}: after the restart {c.holding()}, the change p={p}")
                    if node == "agent":
                        time.sleep(1.0)
                        out["resweeps"] += sum(1 for t, a in c.alphas if t > t_kill and a.sweep_ms > 0)
        finally:
            c.close()
    for key in ("start_to_ready_s", "ready_to_first_decision_s"):
        out[key] = {k: {"median": sorted(v)[len(v) // 2] if v else None, "max": max(v) if v else None, "n": len(v)}
                    for k, v in out[key].items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="frozenlake")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cycles", type=int, metavar="N", help="N rounds of change, kill -9, restart per node, with "
                                                            "--state-dir (FrozenLake)")
    ap.add_argument("--out", metavar="DIR", help="with --cycles: write DIR/restart_cycles.json")
    ap.add_argument("--no-state-dir", action="store_true", help="with --cycles: the nodes keep nothing (the baseline)")
    args = ap.parse_args()
    if args.cycles is not None:
        res = cycles(args.cycles, keep=not args.no_state_dir)
        res["command"] = " ".join([".venv/bin/python benchmarks/restarts.py", *sys.argv[1:]])
        if args.out:
            from pathlib import Path

            name = "restart_cycles_no_state_dir.json" if args.no_state_dir else "restart_cycles.json"
            Path(args.out, name).write_text(json.dumps(res, indent=1) + "\n")
    else:
        res = measure(args.env)
    print(json.dumps(res) if args.json else json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
