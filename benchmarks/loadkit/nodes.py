"""The nodes as processes for the load benchmarks: spawn and stop them (:class:`Nodes`), their memory, CPU
and sweep child, samples of both over a run (:class:`Sampler`), statistics of a series."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agent.nodes.harness import free_port
from agent.nodes.runtime import query_status
from schemas import keys
from schemas.messages import (
    NodeStatus,
)

REPO = Path(__file__).resolve().parents[2]


# -------------------------------------------------------------------------------------------- small helpers
def stats(values: list[float] | np.ndarray) -> dict[str, float | int | None]:
    """p50 / p99 / max / mean / n of ``values`` (None where empty)."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"n": 0, "p50": None, "p99": None, "max": None, "mean": None}
    return {"n": int(a.size), "p50": round(float(np.percentile(a, 50)), 3),
            "p99": round(float(np.percentile(a, 99)), 3), "max": round(float(a.max()), 3),
            "mean": round(float(a.mean()), 3)}


def rss_mb(pid: int) -> float | None:
    """Resident set size of process ``pid`` in MiB (``VmRSS`` of ``/proc/<pid>/status``), None if gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def steal_s() -> float | None:
    """CPU time the hypervisor took from this VM since boot (``/proc/stat`` steal, all cores), seconds."""
    try:
        with open("/proc/stat") as f:
            return int(f.readline().split()[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def steal_report(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Hypervisor steal over the run, and in each sampling interval where the simulator counted a miss."""
    pts = [(r["t"], r.get("steal_s"), r.get("simulator_misses")) for r in rows]
    pts = [p for p in pts if p[1] is not None and p[2] is not None]
    if len(pts) < 2:
        return {"total_s": None}
    deltas = [(b[0], b[1] - a[1], b[2] - a[2]) for a, b in zip(pts, pts[1:], strict=False)]
    steals = sorted(d[1] for d in deltas)
    return {"total_s": round(pts[-1][1] - pts[0][1], 3),
            "per_interval_ms_p50": round(1e3 * steals[len(steals) // 2], 1),
            "per_interval_ms_max": round(1e3 * steals[-1], 1),
            "miss_intervals": [{"t": t, "misses": m, "steal_ms": round(1e3 * st, 1)} for t, st, m in deltas if m > 0]}


def cpu_s(pid: int) -> float | None:
    """CPU time (user + system, seconds) used so far by process ``pid``, None if gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def child_pids(pid: int) -> list[int]:
    """Direct children of ``pid`` (every thread's ``/proc/<pid>/task/<tid>/children``)."""
    out: list[int] = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{tid}/children") as f:
                    out.extend(int(x) for x in f.read().split())
            except OSError:
                continue
    except OSError:
        pass
    return out


def sweep_child(pid: int) -> int | None:
    """The pid of the agent's α-sweep worker (a multiprocessing ``spawn_main`` child), if any."""
    for c in child_pids(pid):
        try:
            with open(f"/proc/{c}/cmdline", "rb") as f:
                if b"spawn_main" in f.read():
                    return c
        except OSError:
            continue
    return None


def wait_until(pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll ``pred`` until it is true (True) or ``timeout_s`` passes (False)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(poll_s)
    return bool(pred())


# -------------------------------------------------------------------------------------------- the nodes
class Nodes:
    """The node processes of one run (``python -m agent.cli NODE ...``), logs in ``log_dir/NODE.{out,err}``.

    The simulator listens on ``ep``, the others connect to it. ``crashed()`` names the nodes that exited
    without being asked to; ``stop_all()`` sends SIGTERM, then SIGKILL: no orphans.
    """

    def __init__(self, env: str, run: str, log_dir: Path, ep: str | None = None) -> None:
        self.env, self.run = env, run
        self.ep = ep or f"tcp/127.0.0.1:{free_port()}"
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}
        self.stopped: set[str] = set()
        self.exit_codes: dict[str, int | None] = {}

    def start(self, node: str, *extra: str, listen: bool | None = None) -> subprocess.Popen:
        """Spawn ``node`` with ``extra`` arguments; the simulator listens unless ``listen`` says otherwise."""
        listen = node == "simulator" if listen is None else listen
        net = ["--listen", self.ep] if listen else ["--connect", self.ep]
        cmd = [sys.executable, "-m", "agent.cli", node, "--env", self.env, "--run", self.run, *net, *extra]
        mode = "a" if node in self.procs else "w"  # a restarted node appends to its logs
        out = open(self.log_dir / f"{node}.out", mode)  # files, not pipes: a full pipe would block the node
        err = open(self.log_dir / f"{node}.err", mode)
        p = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=REPO, start_new_session=True,
                             env={**os.environ, "PYTHONUNBUFFERED": "1"})
        out.close()
        err.close()
        self.procs[node] = p
        self.stopped.discard(node)
        return p

    def pid(self, node: str) -> int | None:
        p = self.procs.get(node)
        return p.pid if p is not None else None

    def crashed(self) -> dict[str, int]:
        """Nodes that exited while nobody asked them to: ``{node: exit code}``."""
        return {n: p.returncode for n, p in self.procs.items() if n not in self.stopped and p.poll() is not None}

    def stop(self, node: str, timeout_s: float = 5.0) -> int | None:
        """SIGTERM ``node`` (then SIGKILL after ``timeout_s``); returns its exit code."""
        p = self.procs.get(node)
        if p is None:
            return None
        self.stopped.add(node)
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.exit_codes[node] = p.returncode
        return p.returncode

    def stop_all(self) -> None:
        for n in list(self.procs):
            self.stop(n)

    def stderr_tail(self, node: str, n: int = 2000) -> str:
        try:
            return (self.log_dir / f"{node}.err").read_text()[-n:]
        except OSError:
            return ""

    def exit_summary(self, node: str) -> dict[str, Any] | None:
        """The JSON line a node prints when it exits cleanly."""
        try:
            lines = (self.log_dir / f"{node}.out").read_text().strip().splitlines()
        except OSError:
            return None
        for line in reversed(lines):
            try:
                obj = json.loads(line)
            except ValueError:
                continue
            if isinstance(obj, dict) and obj.get("node") == node:
                return obj
        return None


def teardown(threads: tuple[Any, ...], watcher: Any, sessions: tuple[Any, ...], nodes: Nodes) -> None:
    """Stop the load threads, the watcher and the benchmark's Zenoh sessions, then every node."""
    for thread in threads:
        if thread is not None and thread.is_alive():
            thread.stop()
    if watcher is not None:
        watcher.close()
    for s in sessions:
        if s is not None:
            try:
                s.close()
            except Exception:  # a session already closed by a signal: nothing left to release
                pass
    nodes.stop_all()


# -------------------------------------------------------------------------------------------- burst mode
def wait_for_token(session: Any, run: str, node: str, nodes: Nodes, timeout_s: float) -> None:
    """Block until ``node``'s liveliness token is visible; raise if it exits first or never comes up."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            if any(r.ok is not None for r in session.liveliness().get(keys.alive(run, node), timeout=0.5)):
                return
        except Exception:
            pass
        crashed = nodes.crashed()
        if crashed:
            raise RuntimeError(f"{node} exited during start-up: {crashed}: {nodes.stderr_tail(node, 800)}")
        if time.monotonic() > end:
            raise RuntimeError(f"{node} not up after {timeout_s:.0f} s: {nodes.stderr_tail(node, 800)}")
        time.sleep(0.2)


def exit_on_sigterm() -> None:
    """Turn SIGTERM into SystemExit, so that ``finally`` blocks stop the node processes (no orphans)."""

    def handler(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, handler)


class Sampler(threading.Thread):
    """Every ``every_s``: RSS of each node and the agent's / simulator's status counters; every 0.25 s:
    whether the agent's α-sweep process is alive."""

    def __init__(self, session: Any, run: str, nodes: Nodes, every_s: float = 2.0,
                 status_of: tuple[str, ...] = ("agent", "simulator")) -> None:
        super().__init__(daemon=True, name="sampler")
        self.session, self.run_name, self.nodes, self.every_s, self.status_of = session, run, nodes, every_s, status_of
        self._halt = threading.Event()
        self.t0 = time.monotonic()
        self.rows: list[dict[str, Any]] = []
        self.sweep_samples = 0
        self.sweep_hits = 0
        self._worker_cpu: float | None = None
        self.sweep_rss_max = 0.0

    def sample(self) -> None:
        row: dict[str, Any] = {"t": round(time.monotonic() - self.t0, 3), "steal_s": steal_s()}
        for n in self.nodes.procs:
            pid = self.nodes.pid(n)
            row[f"rss_{n}"] = rss_mb(pid) if pid else None
            row[f"cpu_{n}"] = cpu_s(pid) if pid else None
        for n in self.status_of:
            st = query_status(self.session, self.run_name, n, 0.5)
            if st is not None:
                row[f"{n}_decisions"] = st.decisions
                row[f"{n}_misses"] = st.deadline_misses
                row[f"{n}_overruns"] = st.overruns
                row[f"{n}rejected_of"] = sum(v for k, v in st.rejected.items() if k != "dropped-stale-state")
                if n == "agent":
                    row["agent_dropped"] = st.rejected.get("dropped-stale-state", 0)
        self.rows.append(row)

    def run(self) -> None:
        next_full = 0.0
        while not self._halt.is_set():
            now = time.monotonic()
            agent = self.nodes.pid("agent")
            if agent is not None:
                child = sweep_child(agent)
                self.sweep_samples += 1
                if child is not None:  # the persistent sweep worker: running while its CPU time grows
                    used = cpu_s(child)
                    if used is not None and self._worker_cpu is not None and used - self._worker_cpu > 0.02:
                        self.sweep_hits += 1
                    self._worker_cpu = used
                    self.sweep_rss_max = max(self.sweep_rss_max, rss_mb(child) or 0.0)
            if now >= next_full:
                self.sample()
                next_full = now + self.every_s
            self._halt.wait(0.25)

    def stop(self) -> None:
        self._halt.set()
        self.join(10)

    def rss(self, node: str) -> dict[str, float | None]:
        vals = [r[f"rss_{node}"] for r in self.rows if r.get(f"rss_{node}") is not None]
        if not vals:
            return {"start": None, "end": None, "max": None}
        return {"start": round(vals[0], 1), "end": round(vals[-1], 1), "max": round(max(vals), 1)}


# -------------------------------------------------------------------------------------------- the benchmark
def node_status_of(session: Any, run: str, node: str, timeout_s: float = 3.0) -> NodeStatus | None:
    return query_status(session, run, node, timeout_s)


def rejected_of(st: NodeStatus | None) -> dict[str, int]:
    return {k: v for k, v in sorted((st.rejected if st else {}).items()) if k != "dropped-stale-state"}


__all__ = ["Nodes", "REPO", "Sampler", "child_pids", "cpu_s", "exit_on_sigterm", "node_status_of", "rejected_of",
           "rss_mb", "stats", "steal_report", "steal_s", "sweep_child", "teardown", "wait_for_token",
           "wait_until"]
