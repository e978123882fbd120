"""Hostile and changing input for the load benchmarks: bad payloads of every kind for every key
(:class:`Hostile`), a flooder that publishes them at a rate (:class:`Flooder`), and a change injector that
keeps the agent's α sweep busy (:class:`ChangeInjector`)."""

from __future__ import annotations

import math
import random
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import msgpack

from agent.envs import default_params
from loadkit.watch import KEY_NAMES, MESSAGE_OF, Watcher, key_expr
from schemas import keys
from schemas.messages import (
    ChangeCommand,
    Decision,
    Message,
    ParamEstimate,
    State,
    TrueParams,
)
from schemas.wire import MAX_PAYLOAD, encode

#: Gravity values the change injector cycles through (CartPole).
GRAVITIES = ("20", "50", "9.8")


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
                est_version = self.w.estimates[-1][2]
            if not self._wait(lambda v=est_version: any(a.params_version == v for _, a in self.w.alphas[-3:]),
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


__all__ = ["BAD_OBS", "BAD_PARAMS", "BAD_SETS", "ChangeInjector", "Flooder", "GENERIC_KINDS", "GRAVITIES", "Hostile",
           "KEY_KINDS", "N_ACTIONS", "OBS", "OTHER_ENV", "VALID_KINDS", "VALID_SET", "deadline_mix",
           "kinds_for"]
