"""A watcher of a run (:class:`Watcher`): every message of the run's keys as this process receives it, and
the fraction of the run with an α sweep going."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from loadkit.nodes import Nodes
from schemas import keys
from schemas.messages import (
    AlphaSelected,
    ChangeCommand,
    Decision,
    Message,
    ParamEstimate,
    State,
    TrueParams,
)
from schemas.wire import WireError, decode

#: The message carried by each key a node subscribes to, by short name.
KEY_NAMES = ("state", "estimate", "decision", "change", "true_params")


MESSAGE_OF: dict[str, type[Message]] = {"state": State, "estimate": ParamEstimate, "decision": Decision,
                                        "change": ChangeCommand, "true_params": TrueParams}


def key_expr(run: str, name: str) -> str:
    """The Zenoh key of message ``name`` in ``run``."""
    return {"state": keys.state, "estimate": keys.estimate, "decision": keys.decision, "change": keys.change,
            "true_params": keys.true_params}[name](run)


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
        self.estimates: list[tuple[float, int, int]] = []  # (monotonic time, seq, params version)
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
        # the params version it names is the one AlphaSelected and Decision carry
        self.estimates.append((time.monotonic(), e.seq, e.version))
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


def sweep_fraction(estimates: list[tuple[float, int, int]], alphas: list[tuple[float, AlphaSelected]], t0: float,
                   t1: float) -> tuple[float, int, int]:
    """Share of ``[t0, t1]`` with an α sweep running, from message times: a sweep runs from its estimate's
    arrival until its ``AlphaSelected`` (or the next estimate, which cancels it). Returns
    ``(fraction, completed, cancelled)``."""
    done = {a.params_version: t for t, a in alphas}
    total, completed, cancelled = 0.0, 0, 0
    for i, (t_est, _seq, version) in enumerate(estimates):
        nxt = estimates[i + 1][0] if i + 1 < len(estimates) else t1
        end = done.get(version)
        if end is not None and end <= nxt:
            completed += 1
        else:
            end = nxt
            cancelled += i + 1 < len(estimates)
        lo, hi = max(t_est, t0), min(end, t1)
        total += max(0.0, hi - lo)
    return (total / (t1 - t0) if t1 > t0 else 0.0), completed, cancelled


__all__ = ["KEY_NAMES", "MESSAGE_OF", "Watcher", "await_first_decision", "key_expr", "sweep_fraction"]
