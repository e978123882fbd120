"""The change detector node: estimates of the current parameters, pushed to the agent.

``noise`` mode (the paper's): on every true-parameter change, publish true + N(0, σ) per named
parameter, clipped to its valid range. ``estimate`` mode: fit the parameters from the observed
transitions (never reading the true ones) and publish only when a change test fires
(:mod:`agent.estimation.estimators`). ``drift`` mode: follow parameters that move every step
(:mod:`agent.estimation.drift`): after every observed transition publish the drift estimator's estimate
of the params in force, when it differs from the last one published. ``drift_episodes``: ``restart``
(a new episode starts the estimator again from the start params, as a drifting world restarts them),
``pool`` (one estimator told the episode step: a schedule that restarts with every episode) or
``continue`` (a drift that goes on across episodes). The latest estimate is also served by
a queryable on the same key, so a restarted agent recovers it.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from agent.envs import get as get_env
from agent.envs import noisy_estimate
from agent.models import ParamError
from agent.nodes.runtime import NodeCore, query_status
from schemas import keys
from schemas.messages import ParamEstimate, State, TrueParams
from schemas.wire import CONTENT_TYPE, encode

log = logging.getLogger("pamcts.detector")


class DetectorNode:
    """Publishes :class:`ParamEstimate` messages; ``serve(stop)`` returns when ``stop`` is set."""

    def __init__(self, env: str, run: str, session: Any, *, mode: str = "noise", sigma: dict[str, float] | None = None,
                 seed: int = 0, sets: dict[str, str] | None = None, drift: dict[str, Any] | None = None,
                 drift_episodes: str = "restart") -> None:
        if mode not in ("noise", "estimate", "drift"):
            raise ParamError("mode", f"{mode!r}; accepted: noise, estimate, drift")
        if drift_episodes not in ("restart", "pool", "continue"):
            raise ParamError("drift_episodes", f"{drift_episodes!r}; accepted: restart, pool, continue")
        self.spec = get_env(env)
        self.env, self.run, self.mode = env, run, mode
        initial = self.spec.make_params(sets)
        self.sigma = dict(sigma or {})
        self.rng = np.random.default_rng(seed)
        self.core = NodeCore("detector", run, session)
        self.cv = threading.Condition()
        self.inbox: list[Any] = []
        self.seq = 0
        self.true_version = -1
        self.true_wall_time = float("-inf")
        self.true_params: dict | None = None
        self.published = 0  # estimates published
        self.latest: ParamEstimate | None = None
        self.estimator = None
        self.drift_episodes = drift_episodes
        if mode in ("estimate", "drift"):
            from agent.envs import make_drift_estimator, make_estimator

            self.estimator = make_estimator(env, initial) if mode == "estimate" else \
                make_drift_estimator(env, initial, **dict(drift or {}))
            self.model = self.spec.make_model(initial)
            self.prev: State | None = None
            self.core.subscribe(keys.state(run), State, self._enqueue)
        else:
            noisy_estimate(env, initial, self.sigma, self.rng)  # validate σ keys now
            self.core.subscribe(keys.true_params(run), TrueParams, self._enqueue)
        self._latest_q = session.declare_queryable(keys.estimate(run), self._answer_latest)
        if mode == "noise":
            self._recover()
        self.core.watch_peers()
        self.core.ready()

    def _recover(self) -> None:
        """A (re)started detector asks the simulator for the true params in force and estimates them."""
        st = query_status(self.core.session, self.run, "simulator", 1.0)
        if st is not None and st.params is not None:
            self._enqueue(TrueParams(run=self.run, env=self.env, params=st.params, version=st.params_version,
                                     wall_time=time.time()))

    def _enqueue(self, msg: Any) -> None:
        with self.cv:
            if len(self.inbox) > 10_000:  # bounded: a flood must not grow memory
                self.core.reject("inbox-full", "detector inbox full")
                return
            self.inbox.append(msg)
            self.cv.notify_all()

    def _answer_latest(self, query: Any) -> None:
        est = self.latest
        if est is not None:
            query.reply(keys.estimate(self.run), encode(est), encoding=CONTENT_TYPE)

    def _publish(self, params: Any, sigma: dict[str, float], source: str) -> None:
        # Sequence numbers are wall-clock milliseconds (strictly increasing), so a restarted detector
        # still numbers above what the agent has seen.
        self.seq = max(self.seq + 1, int(time.time() * 1000))
        est = ParamEstimate(run=self.run, env=self.env, params=params.to_dict(), sigma=sigma, source=source,
                            seq=self.seq, true_version=self.true_version if self.true_version >= 0 else None,
                            wall_time=time.time())
        self.latest = est
        self.published += 1
        self.core.publish(keys.estimate(self.run), est)
        log.log(logging.DEBUG if self.mode == "drift" else logging.INFO, "detector: estimate #%d (%s): %s",
                self.seq, source, est.params)
        with self.core.lock:
            self.core.status_fields = {"params": est.params, "params_version": est.version, "estimate_seq": self.seq}

    def _handle(self, msg: Any) -> None:
        if isinstance(msg, TrueParams):
            if msg.env != self.env:
                self.core.reject("wrong-env", f"params of {msg.env}")
                return
            if msg.version == self.true_version and msg.params == self.true_params:
                return  # the same params again (start-up query and publication overlap): idempotent
            # Old only if older in both version and the simulator's wall time: a restarted simulator counts
            # from 0 again, and one forged far-future version must not make the detector deaf for good.
            if msg.version <= self.true_version and msg.wall_time <= self.true_wall_time:
                self.core.reject("old-seq", f"true params version {msg.version} ≤ {self.true_version}")
                return
            first = self.true_version < 0
            self.true_version = msg.version
            self.true_wall_time = msg.wall_time
            self.true_params = msg.params
            true = self.spec.params_from_dict(msg.params)
            if first and msg.version == 0 and true == self.spec.stationary_params(true):
                return  # the stationary start is not a change
            self._publish(noisy_estimate(self.env, true, self.sigma, self.rng), self.sigma, "noise-model")
        elif isinstance(msg, State):
            prev, self.prev = self.prev, msg
            if msg.step == 0 or prev is None or prev.episode != msg.episode or prev.step + 1 != msg.step:
                if self.mode == "estimate" or self.drift_episodes == "restart":
                    self.estimator.reset_episode()
                if self.mode == "drift":
                    self._publish_drift()
                return
            if msg.action is None:
                return
            decode = self.spec.decode
            if self.mode == "drift":
                self.estimator.observe(decode(self.model, prev.observation, prev.step, prev.snapshot), msg.action,
                                       decode(self.model, msg.observation, msg.step, msg.snapshot),
                                       t=prev.step if self.drift_episodes == "pool" else None)
                self._publish_drift()
                return
            est = self.estimator.observe(decode(self.model, prev.observation, prev.step, prev.snapshot), msg.action,
                                         decode(self.model, msg.observation, msg.step, msg.snapshot))
            if est is not None:
                self._publish(est.params, dict(est.sigma), "transition-estimate")

    def _publish_drift(self) -> None:
        """The drift estimate of the params in force, when it differs from the last one published."""
        params = self.estimator.params()
        if self.latest is None or self.latest.params != params.to_dict():
            self._publish(params, self.estimator.sigma(), "drift-estimate")

    def serve(self, stop: threading.Event) -> dict[str, Any]:
        """Estimate until ``stop``; returns a summary (printed as the node's last stdout line)."""
        while not stop.is_set():
            with self.cv:
                if not self.inbox:
                    self.cv.wait(0.05)
                batch, self.inbox = self.inbox, []
            for msg in batch:
                try:
                    self._handle(msg)
                except (ParamError, ValueError) as e:
                    self.core.reject("validation", str(e))
        return {"estimates": self.published, "last_estimate_seq": self.seq, "true_params_version": self.true_version,
                "received": self.core.received, "rejected": dict(self.core.rejected)}

    def close(self) -> None:
        try:
            self._latest_q.undeclare()
        except Exception:
            pass
        self.core.close()
