"""The live dashboard's feed: one run's messages, read-only, aggregated into bounded buffers.

:class:`RunView` turns decoded messages into what the page draws (pure; no Zenoh). :class:`Feed`
subscribes to the run's keys — the same ones ``pamcts watch`` reads — and never publishes or declares a
liveliness token. Its Zenoh callbacks only append ``(topic, payload, arrival time)`` to one bounded
deque: the nodes publish with congestion control BLOCK, so a subscriber that did real work in its
callback could hold a publisher up. A drain thread decodes and aggregates every 100 ms; a poller asks
the status queryables every 2 s; the HTTP side reads :meth:`Feed.snapshot`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter, OrderedDict, deque
from typing import Any

from schemas import keys
from schemas.messages import AlphaSelected, Decision, NodeStatus, ParamEstimate, State, TrueParams
from schemas.wire import MAX_PAYLOAD, WireError, decode

#: topic -> the message class on its key.
TOPICS: dict[str, type] = {"state": State, "decision": Decision, "true_params": TrueParams,
                           "estimate": ParamEstimate, "alpha": AlphaSelected}
#: what else arrives through the inbox: the status replies the poller gets.
CLASSES: dict[str, type] = {**TOPICS, "status": NodeStatus}
DECISION_COLUMNS = ("t", "action", "alpha", "iterations", "decision_ms", "latency_ms", "met", "version")
NODES = keys.NODES


def _key(run: str, topic: str) -> str:
    return {"state": keys.state, "decision": keys.decision, "true_params": keys.true_params,
            "estimate": keys.estimate, "alpha": keys.alpha}[topic](run)


def _percentile(values: list[float], q: float) -> float | None:
    """The ``q``-th percentile (nearest rank) of ``values``; None when there are none."""
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q / 100 * len(s)) - 1))]


class ReturnStats:
    """Episodes, mean, standard error, min and max of a stream of returns, in constant memory (Welford)."""

    def __init__(self) -> None:
        self.n, self.mean, self.m2 = 0, 0.0, 0.0
        self.min, self.max = math.inf, -math.inf

    def add(self, x: float) -> None:
        self.n += 1
        delta = x - self.mean
        self.mean += delta / self.n
        self.m2 += delta * (x - self.mean)
        self.min, self.max = min(self.min, x), max(self.max, x)

    def to_dict(self) -> dict[str, Any]:
        se = math.sqrt(self.m2 / (self.n - 1) / self.n) if self.n > 1 else None
        return {"episodes": self.n, "mean": self.mean, "se": se, "min": self.min, "max": self.max}


class RunView:
    """What the dashboard shows of one run, built from the messages in arrival order (bounded memory).

    Times are arrival times at the dashboard (seconds since the epoch), so the state-to-decision latency
    (state arrived → its decision arrived) needs no clock shared with the nodes.
    """

    def __init__(self, points: int = 1200, seconds: int = 600, events: int = 200, episodes: int = 2000) -> None:
        self.decisions: dict[str, deque] = {c: deque(maxlen=points) for c in DECISION_COLUMNS}
        self.per_second: OrderedDict[int, list[int]] = OrderedDict()  # second -> [decisions, late, over budget]
        self.seconds = seconds
        self.state_arrival: OrderedDict[tuple[int, int], float] = OrderedDict()
        self.latest: dict[str, Any] | None = None
        self.counts: Counter[str] = Counter()
        self.decision_ms: deque[float] = deque(maxlen=points)
        self.latency_ms: deque[float] = deque(maxlen=points)
        self.true_params: deque[dict[str, Any]] = deque(maxlen=events)
        self.estimates: deque[dict[str, Any]] = deque(maxlen=events)
        self.alphas: deque[dict[str, Any]] = deque(maxlen=events)
        self.episodes: deque[dict[str, Any]] = deque(maxlen=episodes)
        self.open_episode: dict[str, Any] | None = None  # {"episode", "return", "version"} since its step 0
        self.returns: dict[str, ReturnStats] = {}  # version group -> its episodes' returns
        self.alive: dict[str, dict[str, Any]] = {}
        self.status: dict[str, dict[str, Any]] = {}

    def _bin(self, t: float) -> list[int]:
        sec = int(t)
        row = self.per_second.get(sec)
        if row is None:
            row = self.per_second[sec] = [0, 0, 0]
            while len(self.per_second) > self.seconds:
                self.per_second.popitem(last=False)
        return row

    def on_state(self, s: State, t: float) -> None:
        self.counts["states"] += 1
        self.state_arrival[(s.episode, s.step)] = t
        while len(self.state_arrival) > 4096:
            self.state_arrival.popitem(last=False)
        if s.late:
            self.counts["late"] += 1
            self._bin(t)[1] += 1
        if s.action is None and s.step == 0:  # a reset: the episode's return counts from here
            self.open_episode = {"episode": s.episode, "return": s.reward, "version": s.params_version}
        elif self.open_episode is not None and self.open_episode["episode"] == s.episode:
            self.open_episode["return"] += s.reward
        if (s.terminated or s.truncated) and self.open_episode is not None and \
                self.open_episode["episode"] == s.episode:
            self._end_episode(s, t)

    def _end_episode(self, s: State, t: float) -> None:
        ep, self.open_episode = self.open_episode, None
        first = ep["version"]
        group = f"v{first}" if first == s.params_version else f"v{first}→v{s.params_version}"
        self.episodes.append({"t": t, "episode": s.episode, "return": ep["return"], "steps": s.step,
                              "group": group, "terminated": s.terminated})
        self.returns.setdefault(group, ReturnStats()).add(ep["return"])

    def on_decision(self, d: Decision, t: float) -> None:
        self.counts["decisions"] += 1
        row = self._bin(t)
        row[0] += 1
        if not d.deadline_met:
            self.counts["over_budget"] += 1
            row[2] += 1
        sent = self.state_arrival.pop((d.episode, d.step), None)
        latency = None if sent is None else (t - sent) * 1e3
        for c, v in zip(DECISION_COLUMNS, (t, d.action, d.alpha, d.iterations, d.decision_ms, latency,
                                           d.deadline_met, d.params_version), strict=True):
            self.decisions[c].append(v)
        self.decision_ms.append(d.decision_ms)
        if latency is not None:
            self.latency_ms.append(latency)
        self.latest = {"t": t, "episode": d.episode, "step": d.step, "action": d.action, "alpha": d.alpha,
                       "q": d.q_values, "g": d.g_values, "iterations": d.iterations, "decision_ms": d.decision_ms,
                       "deadline_met": d.deadline_met, "version": d.params_version}

    def on_true_params(self, m: TrueParams, t: float) -> None:
        row = {"t": t, "version": m.version, "params": m.params, "source": "wire"}
        for i, p in enumerate(self.true_params):
            if p["version"] == m.version:
                if p["source"] == "status":  # the message itself beats what a status reply said of it
                    self.true_params[i] = row
                return
        self.true_params.append(row)

    def on_estimate(self, m: ParamEstimate, t: float) -> None:
        if any(e["seq"] == m.seq for e in self.estimates):
            return
        self.estimates.append({"t": t, "seq": m.seq, "params": m.params, "sigma": m.sigma, "source": m.source,
                               "true_version": m.true_version, "version": m.version})

    def on_alpha(self, m: AlphaSelected, t: float) -> None:
        self.alphas.append({"t": t, "alpha": m.alpha, "scores": m.scores, "stderr": m.stderr or {},
                            "episodes": m.episodes or {}, "sweep_ms": m.sweep_ms,
                            "iterations": m.iterations_per_decision, "version": m.params_version})

    def on_alive(self, node: str, alive: bool, t: float) -> None:
        self.alive[node] = {"alive": alive, "since": t}

    def on_status(self, st: NodeStatus, t: float) -> None:
        self.status[st.node] = {"t": t, **st.model_dump(mode="json", exclude={"schema_version", "kind", "run"})}
        known = any(p["version"] == st.params_version for p in self.true_params)
        if st.node == "simulator" and st.params is not None and not known:  # in force before we joined
            self.true_params.append({"t": t, "version": st.params_version, "params": st.params, "source": "status"})

    def changes(self) -> list[dict[str, Any]]:
        """Every params version: the true params, the first estimate made for it (the estimate's ``true_version``;
        an estimate that names none: the first to arrive after it, before the next), and that estimate's α sweep."""
        rows = []
        versions = list(self.true_params)
        for i, p in enumerate(versions):
            end = versions[i + 1]["t"] if i + 1 < len(versions) else math.inf
            est = next((e for e in self.estimates if e.get("true_version") == p["version"]), None) or next(
                (e for e in self.estimates if e.get("true_version") is None and p["t"] <= e["t"] < end), None)
            sweep = None if est is None else next((a for a in self.alphas if a["version"] == est["version"]), None)
            rows.append({**p, "estimate": est, "estimate_delay_s": None if est is None else est["t"] - p["t"],
                         "sweep": sweep, "sweep_delay_s": None if sweep is None else sweep["t"] - p["t"]})
        return rows

    def by_version(self) -> list[dict[str, Any]]:
        """Episode returns per params version group: episodes, mean ± s.e., min, max."""
        return [{"group": group, **stats.to_dict()} for group, stats in self.returns.items()]

    def snapshot(self, now: float) -> dict[str, Any]:
        """Everything the page draws, as JSON-able data."""
        # every full second from the first bin on (a second without messages is a zero), at most `seconds`
        first = next(iter(self.per_second), int(now))
        secs = list(range(max(first, int(now) - self.seconds), int(now)))
        zero = [0, 0, 0]
        return {
            "now": now,
            "counts": dict(self.counts),
            "decisions": {c: list(v) for c, v in self.decisions.items()},
            "per_second": {"t": secs, **{name: [self.per_second.get(s, zero)[i] for s in secs]
                                         for i, name in enumerate(("decisions", "late", "over_budget"))}},
            "latest": self.latest,
            "decision_ms": {"p50": _percentile(list(self.decision_ms), 50),
                            "p99": _percentile(list(self.decision_ms), 99)},
            "latency_ms": {"p50": _percentile(list(self.latency_ms), 50),
                           "p99": _percentile(list(self.latency_ms), 99)},
            "changes": self.changes(),
            "alphas": list(self.alphas),
            "episodes": list(self.episodes),
            "returns_by_version": self.by_version(),
            "nodes": {n: {"alive": self.alive.get(n, {}).get("alive", False),
                          "since": self.alive.get(n, {}).get("since"), "status": self.status.get(n)} for n in NODES},
        }


class Feed:
    """A read-only Zenoh subscriber of one run feeding a :class:`RunView` (call :meth:`close` at the end)."""

    def __init__(self, session: Any, run: str, inbox: int = 100_000, status_every_s: float = 2.0) -> None:
        self.session, self.run = session, run
        self.view = RunView()
        self.lock = threading.Lock()
        self.inbox: deque[tuple[str, Any, float]] = deque(maxlen=inbox)
        self.received: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.dropped = 0
        self._count_lock = threading.Lock()
        self.started = time.time()
        self.stop = threading.Event()
        self.status_every_s = status_every_s
        self._subs = [session.declare_subscriber(_key(run, topic), self._callback(topic)) for topic in TOPICS]
        self._subs.append(session.liveliness().declare_subscriber(keys.alive(run, "*"), self._callback("alive"),
                                                                  history=True))
        self._threads = [threading.Thread(target=self._drain_loop, name="dashboard-drain", daemon=True),
                         threading.Thread(target=self._status_loop, name="dashboard-status", daemon=True)]
        for th in self._threads:
            th.start()

    def _callback(self, topic: str) -> Any:
        inbox = self.inbox

        def callback(sample: Any) -> None:
            if len(inbox) == inbox.maxlen:
                with self._count_lock:
                    self.dropped += 1
            if topic == "alive":
                inbox.append((topic, (str(sample.key_expr), str(sample.kind)), time.time()))
                return
            size = len(sample.payload)  # an oversized payload is refused before it is copied: its size stands for it
            inbox.append((topic, size if size > MAX_PAYLOAD else sample.payload.to_bytes(), time.time()))
        return callback

    def drain(self) -> None:
        """Decode and aggregate what arrived; a malformed message is counted by reason and skipped."""
        with self.lock:  # one drainer at a time: messages are applied in arrival order
            while self.inbox:
                self._apply(*self.inbox.popleft())

    def _apply(self, topic: str, payload: Any, t: float) -> None:
        self.received[topic] += 1
        if topic == "alive":
            key, kind = payload
            self.view.on_alive(key.rsplit("/", 1)[-1], kind.endswith("PUT"), t)
            return
        if isinstance(payload, int):  # an oversized payload, not kept
            self.rejected[f"{topic}: oversized"] += 1
            return
        try:
            msg = decode(CLASSES[topic], payload)
        except WireError as e:
            self.rejected[f"{topic}: {e.reason}"] += 1
            return
        if msg.run != self.run:
            self.rejected[f"{topic}: wrong-run"] += 1
            return
        getattr(self.view, f"on_{topic}")(msg, t)

    def _drain_loop(self) -> None:
        while not self.stop.wait(0.1):
            self.drain()

    def _status_loop(self) -> None:
        self._latest_estimate()
        while not self.stop.is_set():
            self.poll_status()
            self.stop.wait(self.status_every_s)

    def _latest_estimate(self) -> None:
        """The detector's latest estimate (its queryable), for a dashboard that joins after it was published."""
        for reply in self._get(keys.estimate(self.run)):
            self.inbox.append(("estimate", reply.ok.payload.to_bytes(), time.time()))

    def _get(self, key: str) -> list[Any]:
        try:
            return [r for r in self.session.get(key, timeout=1.0) if r.ok is not None]
        except Exception:  # a closed session or a failed query: nothing this round
            return []

    def poll_status(self) -> None:
        """Ask every node's status queryable once; the replies join the inbox behind what came before."""
        for reply in self._get(keys.status(self.run, "*")):
            self.inbox.append(("status", reply.ok.payload.to_bytes(), time.time()))

    def snapshot(self) -> dict[str, Any]:
        """The page's data now (drains the inbox first, so it is never older than the last message)."""
        self.drain()
        with self.lock:
            snap = self.view.snapshot(time.time())
            with self._count_lock:
                dropped = self.dropped
            snap.update(run=self.run, started=self.started, received=dict(self.received),
                        rejected=dict(self.rejected), dropped=dropped, pending=len(self.inbox))
        return snap

    def close(self) -> None:
        """Stop the threads and undeclare the subscribers (the session is the caller's)."""
        self.stop.set()
        for th in self._threads:
            th.join(3)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
