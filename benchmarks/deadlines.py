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
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from agent.envs import default_params
from agent.nodes.harness import free_port, wait_for_port
from agent.nodes.runtime import open_session, query_status, zenoh_config
from schemas import keys
from schemas.messages import (
    AlphaSelected,
    ChangeCommand,
    Decision,
    Message,
    NodeStatus,
    ParamEstimate,
    State,
    TrueParams,
)
from schemas.wire import MAX_PAYLOAD, WireError, decode, encode

REPO = Path(__file__).resolve().parents[1]

#: Gravity values the change injector cycles through (CartPole).
GRAVITIES = ("20", "50", "9.8")
#: The message carried by each key a node subscribes to, by short name.
KEY_NAMES = ("state", "estimate", "decision", "change", "true_params")
MESSAGE_OF: dict[str, type[Message]] = {"state": State, "estimate": ParamEstimate, "decision": Decision,
                                        "change": ChangeCommand, "true_params": TrueParams}


def key_expr(run: str, name: str) -> str:
    """The Zenoh key of message ``name`` in ``run``."""
    return {"state": keys.state, "estimate": keys.estimate, "decision": keys.decision, "change": keys.change,
            "true_params": keys.true_params}[name](run)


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


def await_first_decision(nodes: Nodes, watcher: Watcher, timeout_s: float) -> None:
    """Block until the watcher saw a decision; raise if a node exits first or nothing comes in time."""
    end = time.monotonic() + timeout_s
    while not watcher.decisions:
        crashed = nodes.crashed()
        if crashed:
            raise RuntimeError(f"node(s) exited during start-up: {crashed}: "
                               + " | ".join(nodes.stderr_tail(n, 600) for n in crashed))
        if time.monotonic() > end:
            raise RuntimeError(f"no decision after {timeout_s:.0f} s: "
                               + " | ".join(f"{n}: {nodes.stderr_tail(n, 400)}" for n in nodes.procs))
        time.sleep(0.05)


# -------------------------------------------------------------------------------------------- the watcher
class Watcher:
    """This process's view of a run: real states, decisions, estimates, α events (thread-safe).

    A state is *real* when its ``wall_time`` is later than every real state seen so far: the
    simulator's clock only moves forward, while replays (duplicate or superseded states) carry the
    time of the original. The raw payloads of the latest real messages are kept for the flooder.
    """

    def __init__(self, session: Any, run: str, env: str, ring: int = 200) -> None:
        self.session, self.run, self.env = session, run, env
        self.lock = threading.Lock()
        self.t_start = time.monotonic()
        self.states = 0
        self.terminal = 0
        self.last_wall = -math.inf
        self.state_wall: dict[tuple[int, int], float] = {}
        self.last_state: State | None = None
        self.real_keys: list[tuple[int, int, float]] = []  # (episode, step, arrival s) of real non-terminal states
        self.raws: dict[str, deque[bytes]] = {n: deque(maxlen=ring) for n in KEY_NAMES}
        # decisions: (t since start s, episode, step, decision_ms, deadline_met, e2e_ms | nan, iterations, alpha)
        self.decisions: list[tuple[float, int, int, float, bool, float, int, float]] = []
        self.decided_keys: set[tuple[int, int]] = set()
        self.decision_dups = 0
        self.estimates: list[tuple[float, int]] = []  # (monotonic time, seq)
        self.alphas: list[tuple[float, AlphaSelected]] = []
        self.true_params: list[tuple[float, int]] = []
        self._tp_wall = -math.inf
        self._subs: list[Any] = []

    def subscribe(self, names: tuple[str, ...] = ("state", "decision", "estimate", "true_params", "alpha")) -> None:
        handlers = {"state": (State, self._state), "decision": (Decision, self._decision),
                    "estimate": (ParamEstimate, self._estimate), "true_params": (TrueParams, self._true_params),
                    "alpha": (AlphaSelected, self._alpha)}
        for name in names:
            cls, fn = handlers[name]
            key = keys.alpha(self.run) if name == "alpha" else key_expr(self.run, name)
            self._subs.append(self.session.declare_subscriber(key, self._callback(cls, fn)))

    def _callback(self, cls: type[Message], fn: Callable[[Any, bytes, float], None]) -> Callable[[Any], None]:
        def cb(sample: Any) -> None:
            now = time.time()
            raw = sample.payload.to_bytes()
            try:
                msg = decode(cls, raw)
            except WireError:
                return  # the flood: not ours to count here
            if getattr(msg, "run", self.run) != self.run or getattr(msg, "env", self.env) != self.env:
                return
            with self.lock:
                fn(msg, raw, now)
        return cb

    def _state(self, s: State, raw: bytes, now: float) -> None:
        if s.wall_time <= self.last_wall:
            return  # a replay
        self.last_wall = s.wall_time
        self.states += 1
        self.terminal += bool(s.terminated or s.truncated)
        self.state_wall[(s.episode, s.step)] = s.wall_time
        if not (s.terminated or s.truncated):
            self.real_keys.append((s.episode, s.step, round(time.monotonic() - self.t_start, 3)))
        if len(self.state_wall) > 20_000:  # states dropped by the agent never get a decision
            for k in list(self.state_wall)[:10_000]:
                del self.state_wall[k]
        self.last_state = s
        self.raws["state"].append(raw)

    def _decision(self, d: Decision, raw: bytes, now: float) -> None:
        key = (d.episode, d.step)
        if key in self.decided_keys:
            self.decision_dups += 1
        self.decided_keys.add(key)
        sent = self.state_wall.pop(key, None)
        e2e = (now - sent) * 1e3 if sent is not None else math.nan
        self.decisions.append((time.monotonic() - self.t_start, d.episode, d.step, d.decision_ms, d.deadline_met,
                               e2e, d.iterations, d.alpha))
        self.raws["decision"].append(raw)

    def _estimate(self, e: ParamEstimate, raw: bytes, now: float) -> None:
        if self.estimates and e.seq <= self.estimates[-1][1]:
            return  # a replay
        if e.seq > time.time() * 1000 + 86_400_000:
            return  # a forged far-future sequence number (the agent rejects it: future-seq)
        self.estimates.append((time.monotonic(), e.seq))
        self.raws["estimate"].append(raw)

    def _true_params(self, m: TrueParams, raw: bytes, now: float) -> None:
        if self.true_params and m.version <= self.true_params[-1][1] and m.wall_time <= self._tp_wall:
            return
        self._tp_wall = m.wall_time
        self.true_params.append((time.monotonic(), m.version))
        self.raws["true_params"].append(raw)

    def _alpha(self, a: AlphaSelected, raw: bytes, now: float) -> None:
        self.alphas.append((time.monotonic(), a))

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass


# -------------------------------------------------------------------------------------------- hostile payloads
OBS = {"cartpole": [0.01, -0.02, 0.03, 0.01], "frozenlake": [0.0], "cliffwalking": [36.0]}
OTHER_ENV = {"cartpole": "frozenlake", "frozenlake": "cartpole", "cliffwalking": "cartpole"}
VALID_SET = {"cartpole": {"gravity": "20"}, "frozenlake": {"p": "0.8"}, "cliffwalking": {"p": "0.1"}}
N_ACTIONS = {"cartpole": 2, "frozenlake": 4, "cliffwalking": 4}
BAD_PARAMS: dict[str, list[dict[str, Any]]] = {
    "cartpole": [{"gravity": -9.8}, {"gravity": 0.0}, {"gravity": 1e5}, {"masspole": 1e308}, {"tau": 5.0},
                 {"length": -1.0}, {"slip": [1.5, -0.25, -0.25]}, {"gravity": "9.8"}, {"gravity": True},
                 {"gravity": None}, {"gravity": [9.8]}],
    "frozenlake": [{"slip": [1.5, -0.25, -0.25]}, {"slip": [0.5, 0.5, 0.5]}, {"slip": [1.0]}, {"slip": "1,0,0"},
                   {"map": ["SXF", "FFF", "HFG"]}, {"map": ["FFF", "FFF", "FFG"]}, {"map": "SHF"}, {"gravity": 9.8},
                   {"slip": [1e308, 0.0, 0.0]}],
    "cliffwalking": [{"p": 1.5}, {"p": -0.1}, {"p": 1e308}, {"gravity": 9.8}, {"p": "0.1"}],
}
BAD_SETS: dict[str, list[dict[str, str]]] = {
    "cartpole": [{"gravity": "-9.8"}, {"masspole": "1e308"}, {"gravity": "nan"}, {"gravity": "inf"}, {"tau": "5"},
                 {"gravity": "abc"}, {"warp": "9"}, {"gravity": "1" * 300}, {"p": "0.5"}],
    "frozenlake": [{"p": "2"}, {"p": "-1"}, {"slip": "0.5,0.5,0.5"}, {"p": "nan"}, {"gravity": "9.8"},
                   {"map": "SXF/FFF/HFG"}, {"p": "1/0"}],
    "cliffwalking": [{"p": "1.5"}, {"p": "-0.1"}, {"p": "inf"}, {"gravity": "9.8"}],
}
BAD_OBS: dict[str, list[list[float]]] = {
    "cartpole": [[0.0], [0.0, 0.0, 0.0], [0.0] * 5, [0.0] * 64],
    "frozenlake": [[99.0], [-1.0], [1e18], [3.5], [9.0], [0.0, 1.0]],
    "cliffwalking": [[48.0], [-1.0], [1e18], [36.5], [1e300]],
}

#: Hostile kinds that make sense for every key.
GENERIC_KINDS = ("random-bytes", "empty", "truncated", "not-a-map", "wrong-schema-version", "wrong-kind",
                 "missing-field", "extra-field", "wrong-type", "nan-inf", "oversized", "huge-array", "deep-nesting",
                 "wrong-run", "duplicate", "out-of-order", "far-future")
#: Kinds only some keys have.
KEY_KINDS: dict[str, tuple[str, ...]] = {
    "state": ("unknown-env", "wrong-env", "bad-observation", "extreme-observation"),
    "estimate": ("unknown-env", "wrong-env", "out-of-range-params"),
    "decision": ("nonexistent-step", "other-episode", "bad-action"),
    "change": ("unknown-env", "wrong-env", "out-of-range-params"),
    "true_params": ("unknown-env", "wrong-env", "out-of-range-params"),
}
#: Kinds that are valid messages (replays); the rest is malformed or semantically invalid.
VALID_KINDS = ("duplicate", "out-of-order")


def kinds_for(name: str) -> tuple[str, ...]:
    """Every hostile kind the flood sends on key ``name``."""
    return GENERIC_KINDS + KEY_KINDS[name]


class Hostile:
    """Seeded generator of hostile payloads for the keys of one run.

    Replays (``duplicate``, ``out-of-order``) come from the real payloads the :class:`Watcher` saw (the
    flood never forges a *new* valid message: an unauthenticated peer that does can always steer a run).
    Everything else is malformed (random bytes, truncated msgpack, wrong types, NaN, …) or a
    semantically invalid value (out-of-range params, steps that do not exist, far-future sequence
    numbers) that a node must reject.
    """

    def __init__(self, run: str, env: str, watcher: Watcher, seed: int = 0) -> None:
        self.run, self.env, self.w = run, env, watcher
        self.rng = random.Random(seed)
        self.real_change: bytes | None = None  # set by whoever injects the run's real change

    def _real(self, name: str) -> list[bytes]:
        if name == "change":
            return [self.real_change] if self.real_change else []
        with self.w.lock:
            return list(self.w.raws[name])

    def template(self, name: str) -> dict[str, Any]:
        """A valid message dict of ``name``: the latest real one, else a synthetic one."""
        real = self._real(name)
        if real:
            return msgpack.unpackb(real[-1], raw=False)
        now = time.time()
        env, run = self.env, self.run
        msg: Message
        if name == "state":
            msg = State(run=run, episode=0, step=1, env=env, observation=OBS[env], reward=0.0, terminated=False,
                        truncated=False, wall_time=now)
        elif name == "estimate":
            msg = ParamEstimate(run=run, env=env, params=default_params(env).to_dict(), source="noise-model",
                                seq=1, wall_time=now)
        elif name == "decision":
            msg = Decision(run=run, episode=0, step=0, action=0, alpha=0.5, g_values=[None] * N_ACTIONS[env],
                           iterations=1, decision_ms=1.0, deadline_met=True, params_version=0)
        elif name == "change":
            msg = ChangeCommand(run=run, env=env, set=VALID_SET[env], seq=0)
        else:
            msg = TrueParams(run=run, env=env, params=default_params(env).to_dict(), version=0, wall_time=now)
        return msg.model_dump(mode="json")

    @staticmethod
    def pack(obj: Any) -> bytes:
        return msgpack.packb(obj, use_bin_type=True)

    def payload(self, name: str, kind: str) -> bytes:
        """One hostile payload of ``kind`` for key ``name``."""
        r, t = self.rng, self.template(name)
        cls = MESSAGE_OF[name]
        if kind == "random-bytes":
            return r.randbytes(r.randint(1, 512))
        if kind == "empty":
            return b""
        if kind == "truncated":
            full = self.pack(t)
            return full[: r.randint(1, len(full) - 1)]
        if kind == "not-a-map":
            return self.pack(r.choice([[1, 2, 3], 42, "state", None, 1.5, b"\x00\x01", True, [t]]))
        if kind == "wrong-schema-version":
            return self.pack({**t, "schema_version": r.choice([0, 2, 99, -1, "1", None, 2**40, 1.5])})
        if kind == "wrong-kind":
            other = r.choice([n for n in KEY_NAMES if n != name])
            return self.pack(r.choice([self.template(other), {**t, "kind": r.choice(["x", "", "State", 7])}]))
        if kind == "missing-field":
            required = [f for f, info in cls.model_fields.items() if info.is_required()]
            drop = r.choice(required)
            return self.pack({k: v for k, v in t.items() if k != drop})
        if kind == "extra-field":
            return self.pack({**t, r.choice(["evil", "__class__", "model_config", "x" * 60]): r.choice(
                [1, "x", None, {"a": [1]}])})
        if kind == "wrong-type":
            field = r.choice([f for f in t if f not in ("schema_version", "kind")])
            v = t[field]
            if isinstance(v, bool):
                bad: Any = r.choice([1, "true", None, 0.0])
            elif isinstance(v, int):  # no None: some int fields are optional
                bad = r.choice(["3", 3.5, [3], {"v": 3}, True])
            elif isinstance(v, float):
                bad = r.choice(["1.0", [1.0], None, {"v": 1.0}])
            elif isinstance(v, str):
                bad = r.choice([5, None, ["x"], b"bytes", 1.5])
            elif isinstance(v, list):
                bad = r.choice(["[0, 0]", 5, {"a": 1}, [[0.0]], ["x"] * max(1, len(v))])
            elif isinstance(v, dict):
                bad = r.choice([[1, 2], "x", 5, {"k": {"deep": [1]}}])
            else:  # None (an optional field)
                bad = r.choice(["x", 1.5, [1]])
            return self.pack({**t, field: bad})
        if kind == "nan-inf":
            bad_f = r.choice([math.nan, math.inf, -math.inf])
            return self.pack(self._nan(name, t, bad_f))
        if kind == "oversized":
            return self.pack({**t, "pad": "x" * (MAX_PAYLOAD + r.randint(1, 8192))})
        if kind == "huge-array":
            field = "observation" if name == "state" else r.choice(["pad", "q_values", "g_values"])
            return self.pack({**t, field: [0.0] * r.randint(4097, 6000)})
        if kind == "deep-nesting":
            depth = r.randint(2000, 30_000)
            return b"\x91" * depth + b"\xc0"  # [[[[...nil...]]]]: msgpack's stack limit, not Python's
        if kind == "unknown-env":
            return self.pack({**t, "env": r.choice(["pong", "", "CartPole-v1", "cartpole ", "CARTPOLE", 5, None])})
        if kind == "wrong-env":
            other = OTHER_ENV[self.env]
            if name == "state":
                return self.pack({**t, "env": other, "observation": OBS[other]})
            if name == "change":
                return self.pack({**t, "env": other, "set": VALID_SET[other]})
            return self.pack({**t, "env": other, "params": default_params(other).to_dict()})
        if kind == "wrong-run":
            return self.pack({**t, "run": r.choice(["other", "x" * 100, "../etc", "", "a b", 7])})
        if kind == "duplicate":
            real = self._real(name)
            return real[-1] if real else self.payload(name, "truncated")
        if kind == "out-of-order":
            real = self._real(name)
            if len(real) >= 2:
                return real[r.randrange(0, len(real) - 1)]
            if not real:
                return self.payload(name, "truncated")
            return self.pack(self._older(name, t))
        if kind == "far-future":
            return self.pack(self._future(name, t))
        if kind == "out-of-range-params":
            if name == "change":
                return self.pack({**t, "set": r.choice(BAD_SETS[self.env])})
            return self.pack({**t, "params": {**t.get("params", {}), **r.choice(BAD_PARAMS[self.env])}})
        if kind == "bad-observation":
            return self.pack({**t, "observation": r.choice(BAD_OBS[self.env]), "terminated": False,
                              "truncated": False})
        if kind == "extreme-observation":
            big = r.choice([1e300, -1e300, 1e308, 1e18])
            obs = [big] * len(OBS[self.env]) if self.env == "cartpole" else [r.choice([1e300, 1e18, -1e18])]
            return self.pack({**t, "observation": obs, "terminated": False, "truncated": False})
        if kind == "nonexistent-step":
            return self.pack({**t, "step": min(10**6, t["step"] + r.randint(1, 100_000))})
        if kind == "other-episode":
            return self.pack({**t, "episode": t["episode"] + r.randint(1, 1000)})
        if kind == "bad-action":
            return self.pack({**t, "action": r.randint(N_ACTIONS[self.env], 63)})
        raise ValueError(f"unknown hostile kind {kind!r}")

    def _nan(self, name: str, t: dict[str, Any], x: float) -> dict[str, Any]:
        r = self.rng
        if name == "state":
            field = r.choice(["observation", "reward", "wall_time"])
            if field == "observation":
                obs = list(t["observation"])
                obs[r.randrange(len(obs))] = x
                return {**t, "observation": obs}
            return {**t, field: x}
        if name == "decision":
            field = r.choice(["alpha", "decision_ms", "q_values", "g_values"])
            if field in ("q_values", "g_values"):
                return {**t, field: [x] * N_ACTIONS[self.env]}
            return {**t, field: x}
        if name == "change":
            return {**t, "set": {next(iter(VALID_SET[self.env])): r.choice(["nan", "inf", "-inf", "NaN"])}}
        field = r.choice(["params", "wall_time", "sigma"] if name == "estimate" else ["params", "wall_time"])
        if field == "params":
            p = dict(t["params"])
            k = r.choice([k for k, v in p.items() if isinstance(v, float)] or ["slip"])
            p[k] = [x, 0.0, 0.0] if k == "slip" else x
            return {**t, "params": p}
        if field == "sigma":
            return {**t, "sigma": {"gravity": x}}
        return {**t, field: x}

    def _older(self, name: str, t: dict[str, Any]) -> dict[str, Any]:
        """A message older than ``t``: a lower step, sequence number or version (same wall time)."""
        if name in ("state", "decision"):
            return {**t, "step": max(0, t["step"] - self.rng.randint(1, 50))}
        if name in ("estimate", "change"):
            return {**t, "seq": t["seq"] // 2}
        return {**t, "version": max(0, t["version"] - 1)}

    def _future(self, name: str, t: dict[str, Any]) -> dict[str, Any]:
        """Far-future sequence numbers and steps (wall times kept: a replay with a forged counter)."""
        if name == "state":
            return {**t, "step": 10**6, "terminated": False, "truncated": False}
        if name == "decision":
            return {**t, "step": 10**6}
        if name in ("estimate", "change"):
            return {**t, "seq": self.rng.choice([2**62, 2**53, int(time.time() * 1000) + 10 * 86_400_000])}
        return {**t, "version": self.rng.choice([2**62, 2**40])}


class Flooder(threading.Thread):
    """Publishes ``make()`` → ``(key name, kind, payload)`` at ``rate`` messages/s until ``stop()``.

    Counts what it tried per kind and per key. Publishers use congestion control BLOCK, so every
    message tried is delivered (the rate the machine can sustain is ``achieved_rate``).
    """

    def __init__(self, session: Any, run: str, rate: float, make: Callable[[], tuple[str, str, bytes]]) -> None:
        super().__init__(daemon=True, name="flooder")
        self.session, self.run_name, self.rate, self.make = session, run, float(rate), make
        self._halt = threading.Event()
        self.sent: Counter[str] = Counter()
        self.sent_by_key: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()
        self.t_start = self.t_end = 0.0
        self._pubs: dict[str, Any] = {}

    def _pub(self, name: str) -> Any:
        import zenoh

        if name not in self._pubs:
            self._pubs[name] = self.session.declare_publisher(
                key_expr(self.run_name, name), congestion_control=zenoh.CongestionControl.BLOCK)
        return self._pubs[name]

    def run(self) -> None:
        self.t_start = time.monotonic()
        i = 0
        while not self._halt.is_set():
            due = self.t_start + i / self.rate
            wait = due - time.monotonic()
            if wait > 0:
                self._halt.wait(wait)
            elif wait < -1.0:  # fell behind by over a second: do not burst to catch up
                self.t_start, i = time.monotonic(), 0
            name, kind, data = self.make()
            try:
                self._pub(name).put(data)
                self.sent[kind] += 1
                self.sent_by_key[name] += 1
            except Exception as e:  # e.g. a payload zenoh itself refuses
                self.errors[f"{kind}: {type(e).__name__}"] += 1
            i += 1
        self.t_end = time.monotonic()

    def stop(self) -> None:
        self._halt.set()
        self.join(5)
        for p in self._pubs.values():
            try:
                p.undeclare()
            except Exception:
                pass

    @property
    def total(self) -> int:
        return sum(self.sent.values())

    @property
    def achieved_rate(self) -> float:
        span = (self.t_end or time.monotonic()) - self.t_start
        return self.total / span if span > 0 else 0.0


def deadline_mix(h: Hostile, seed: int) -> Callable[[], tuple[str, str, bytes]]:
    """The deadlines benchmark's flood on the agent's keys: half replays of real states and estimates
    (duplicates and superseded ones), half malformed; 80 % on ``sim/state``, 20 % on ``detector/estimate``."""
    r = random.Random(seed + 1)
    malformed_state = [k for k in kinds_for("state") if k not in VALID_KINDS + ("far-future", "extreme-observation")]
    malformed_est = [k for k in kinds_for("estimate") if k not in VALID_KINDS]

    def make() -> tuple[str, str, bytes]:
        name = "state" if r.random() < 0.8 else "estimate"
        if r.random() < 0.5:
            kind = r.choice(VALID_KINDS)
        else:
            kind = r.choice(malformed_state if name == "state" else malformed_est)
        return name, f"{name}:{kind}", h.payload(name, kind)

    return make


# -------------------------------------------------------------------------------------------- load generators
class ChangeInjector(threading.Thread):
    """Gravity 20 → 50 → 9.8 → … through ``control/change``; the next change goes out as soon as the
    agent has published the α for the previous one's estimate (or after ``max_wait_s``), so a sweep
    is running nearly all the time."""

    def __init__(self, session: Any, run: str, watcher: Watcher, max_wait_s: float = 60.0) -> None:
        super().__init__(daemon=True, name="injector")
        self.session, self.run_name, self.w, self.max_wait_s = session, run, watcher, max_wait_s
        self._halt = threading.Event()
        self.injected: list[tuple[float, int, str]] = []  # (monotonic time, seq, gravity)
        self.no_estimate = 0
        self.no_alpha = 0

    def run(self) -> None:
        i = 0
        while not self._halt.is_set():
            with self.w.lock:
                n_est = len(self.w.estimates)
            g = GRAVITIES[i % len(GRAVITIES)]
            seq = int(time.time() * 1000)
            self.session.put(keys.change(self.run_name), encode(ChangeCommand(run=self.run_name, env="cartpole",
                                                                        set={"gravity": g}, seq=seq)))
            self.injected.append((time.monotonic(), seq, g))
            i += 1
            if not self._wait(lambda n_est=n_est: len(self.w.estimates) > n_est, 10.0):
                self.no_estimate += 1
                continue
            with self.w.lock:
                est_seq = self.w.estimates[-1][1]
            if not self._wait(lambda s=est_seq: any(a.params_version == s for _, a in self.w.alphas[-3:]),
                              self.max_wait_s):
                self.no_alpha += 1

    def _wait(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not self._halt.is_set() and time.monotonic() < end:
            with self.w.lock:
                if pred():
                    return True
            self._halt.wait(0.02)
        return False

    def stop(self) -> None:
        self._halt.set()
        self.join(5)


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
                row[f"{n}_rejected"] = sum(v for k, v in st.rejected.items() if k != "dropped-stale-state")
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


def sweep_fraction(estimates: list[tuple[float, int]], alphas: list[tuple[float, AlphaSelected]], t0: float,
                   t1: float) -> tuple[float, int, int]:
    """Share of ``[t0, t1]`` with an α sweep running, from message times: a sweep runs from its estimate's
    arrival until its ``AlphaSelected`` (or the next estimate, which cancels it). Returns
    ``(fraction, completed, cancelled)``."""
    done = {a.params_version: t for t, a in alphas}
    total, completed, cancelled = 0.0, 0, 0
    for i, (t_est, seq) in enumerate(estimates):
        nxt = estimates[i + 1][0] if i + 1 < len(estimates) else t1
        end = done.get(seq)
        if end is not None and end <= nxt:
            completed += 1
        else:
            end = nxt
            cancelled += i + 1 < len(estimates)
        lo, hi = max(t_est, t0), min(end, t1)
        total += max(0.0, hi - lo)
    return (total / (t1 - t0) if t1 > t0 else 0.0), completed, cancelled


# -------------------------------------------------------------------------------------------- the benchmark
def _status(session: Any, run: str, node: str, timeout_s: float = 3.0) -> NodeStatus | None:
    return query_status(session, run, node, timeout_s)


def _rejected(st: NodeStatus | None) -> dict[str, int]:
    return {k: v for k, v in sorted((st.rejected if st else {}).items()) if k != "dropped-stale-state"}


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
        sim_st = _status(session, run, "simulator")
        crashes = crashes or nodes.crashed()
        nodes.stop("simulator")  # no state after this one: the agent drains its mailbox
        time.sleep(1.0)
        agent_st = _status(session, run, "agent")
        det_st = _status(session, run, "detector")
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
    rejected = {"simulator": _rejected(sim_st), "detector": _rejected(det_st), "agent": _rejected(agent_st)}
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


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_report(report: dict[str, Any], path: Path, figures: Callable[[], list[str]] | None) -> dict[str, Any]:
    """Write ``report`` as JSON to ``path``; then, if ``figures`` is given, draw them and write it again with
    their paths (the numbers are on disk even if drawing fails). Returns ``report``."""
    path.write_text(json.dumps(report, indent=1) + "\n")
    if figures is not None:
        report["figures"] = figures()
        path.write_text(json.dumps(report, indent=1) + "\n")
    return report


def save_figure(fig: Any, path: str) -> str:
    """Lay out, write (110 dpi) and close one figure; returns its path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def deadline_figures(report: dict[str, Any], w: Watcher, out: Path) -> list[str]:
    """Decision-time histogram + CDF with the budget line, e2e latency CDF, RSS over time; returns the paths."""
    plt = _plt()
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
    rej = _rejected(agent_st)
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
    plt = _plt()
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


# -------------------------------------------------------------------------------------------- CLI
def brief(report: dict[str, Any]) -> dict[str, Any]:
    """The report without its time series (what ``--json`` prints)."""
    return {k: v for k, v in report.items() if k not in ("rss_series", "status_series", "series")}


def exit_on_sigterm() -> None:
    """Turn SIGTERM into SystemExit, so that ``finally`` blocks stop the node processes (no orphans)."""

    def handler(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, handler)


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
