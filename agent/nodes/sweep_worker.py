"""The agent daemon's persistent α-sweep worker: one process that runs :class:`~agent.online.SweepRequest` jobs.

Spawned at start (forking after a Zenoh session deadlocks) at idle priority and warmed up (imports, numba
compilation, the stale Q, one tiny sweep) before the agent declares itself ready, so decisions go on with
the current α while a sweep runs and a change costs only the sweep. Jobs are :class:`SweepJob` (a number
and a request); only the newest is run: a shared job number is polled between the sweep's episodes, so a
newer job cancels a running sweep, and an older job still queued is skipped. A worker that dies is
respawned, and the job in flight handed to the new one. An idle worker checks that its agent is still
there and exits when it is not (a SIGKILLed agent cannot tell it).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import time
from dataclasses import dataclass
from typing import Any

from agent.errors import StartupError
from agent.online import SearchCache, StaleQCache, SweepRequest, run_sweep

log = logging.getLogger("pamcts.agent")
#: How often an idle sweep worker checks that the agent that started it is still there (seconds).
PARENT_CHECK_S = 1.0


@dataclass(frozen=True)
class SweepJob:
    """One job of the worker: the request and its number (a newer number cancels and supersedes it)."""

    number: int
    request: SweepRequest


def serve(env: str, warm: SweepRequest, checkpoint: str | None, q_source: str | None, jobs: Any, out: Any,
          latest: Any, ready: Any) -> None:
    """The worker process. Warms up on ``warm``, sets the flag ``ready`` to 1, then serves :class:`SweepJob`
    from ``jobs`` (the newest only: ``latest.value`` is the newest job's number), putting ``(number, result
    dict or None)`` on ``out`` (None: the sweep failed). ``None`` on ``jobs`` ends it."""
    from agent.envs import get as get_env
    from agent.nodes.realtime import background_priority

    parent = os.getppid()  # the agent, before a warm-up it may not live through
    background_priority()  # the decision loop (and the other nodes) always come first on a shared core
    spec = get_env(env)
    qs, searches = StaleQCache(spec, q_source, checkpoint), SearchCache(spec)
    run_sweep(spec, warm.warm_up(), qs(spec.params_from_dict(warm.params)), searches)
    ready.value = 1  # a flag, not an Event: Event.set waits for its waiters, and a killed agent never wakes
    while True:
        try:
            job = jobs.get(timeout=PARENT_CHECK_S)
        except queue.Empty:
            if os.getppid() != parent:  # the agent was killed (SIGKILL: no None came): do not outlive it
                os._exit(0)  # at once: a normal exit would wait to flush queues nobody reads any more
            continue
        if job is None:
            return
        if job.number != latest.value:
            continue  # superseded while it waited: a newer job follows in the queue
        _run(spec, job, qs, searches, latest, out)


def _run(spec: Any, job: SweepJob, qs: StaleQCache, searches: SearchCache, latest: Any, out: Any) -> None:
    """One job; its result (or None, logged, where it failed) on ``out`` unless a newer job cancelled it."""
    n, request = job.number, job.request
    try:
        q = qs(spec.params_from_dict(request.params))
        res = run_sweep(spec, request, q, searches, lambda: latest.value != n)
    except Exception:  # logged here; the agent keeps its α (a crash would only repeat on the respawned worker)
        if n == latest.value:  # (cancelled by a newer job before any of its episodes ended: not a failure)
            log.exception("agent: the α sweep for params version %d failed", request.version)
            out.put((n, None))
        return
    if not res.cancelled and n == latest.value:
        out.put((n, res.to_dict()))


class SweepWorker:
    """The agent's handle on its sweep process: ``submit`` a request, ``poll`` for its result, ``cancel``;
    a worker that died is respawned by ``poll`` with the job in flight."""

    def __init__(self, env: str, warm: SweepRequest, checkpoint: str | None, q_source: str | None = "dqn") -> None:
        self.env, self.warm, self.checkpoint, self.q_source = env, warm, checkpoint, q_source
        self._ctx = mp.get_context("spawn")
        self._latest = self._ctx.Value("q", 0, lock=False)  # the newest job's number: older ones cancel
        self.job: SweepJob | None = None  # in flight: handed again to a respawned worker
        self.respawns = self.submitted = 0
        self.process: Any = None
        self._spawn()

    def _spawn(self) -> None:
        """Start the process (fresh queues: a killed process may have left one half-written)."""
        self._jobs: Any = self._ctx.Queue()
        self._results: Any = self._ctx.Queue()
        self.ready = self._ctx.Value("b", 0, lock=False)  # set to 1 by the worker once warm
        self.process = self._ctx.Process(target=serve, daemon=True, name="pamcts-sweep", args=(
            self.env, self.warm, self.checkpoint, self.q_source, self._jobs, self._results, self._latest, self.ready))
        self.process.start()
        self._spawned = time.monotonic()
        if self.job is not None:
            self._jobs.put(self.job)

    def await_ready(self, timeout_s: float = 300.0) -> None:
        """Wait for the warm-up; StartupError if the process exits during it."""
        end = time.monotonic() + timeout_s
        while not self.ready.value:
            time.sleep(0.05)
            if not self.process.is_alive():
                raise StartupError(f"sweep: the α-sweep worker exited (code {self.process.exitcode}) during its "
                                   "warm-up; its error is above")
            if time.monotonic() > end:
                log.warning("agent: the α-sweep worker is not warm after %.0f s; going on", timeout_s)
                return
        log.info("agent: α-sweep worker ready (pid %d)", self.process.pid)

    def submit(self, request: SweepRequest) -> None:
        """Run ``request`` next; a running sweep is cancelled."""
        self.submitted += 1
        self.job = SweepJob(self._latest.value + 1, request)
        self._latest.value = self.job.number  # before the job is queued: the running sweep sees it and stops
        self._jobs.put(self.job)

    def cancel(self) -> None:
        """Cancel the sweep in flight (its result, if any, is never returned)."""
        self._latest.value += 1
        self.job = None

    def poll(self) -> tuple[SweepRequest, dict | None] | None:
        """The request in flight and its result (None: the sweep failed) once it ended; None before."""
        self._respawn_if_dead()
        try:
            n, res = self._results.get_nowait()
        except queue.Empty:
            return None
        if self.job is None or n != self.job.number:
            return None  # a sweep superseded by a newer one
        job, self.job = self.job, None
        return job.request, res

    def _respawn_if_dead(self) -> None:
        """Respawn a worker that died (killed, out of memory), at most once every 2 s."""
        if self.process is None or self.process.is_alive() or time.monotonic() - self._spawned < 2.0:
            return
        log.warning("agent: the α-sweep worker (pid %s) exited with code %s; respawning it",
                    self.process.pid, self.process.exitcode)
        self._close_queues()
        self.respawns += 1
        self._spawn()

    def _close_queues(self) -> None:
        for q in (self._jobs, self._results):
            q.cancel_join_thread()
            q.close()

    def stop(self) -> None:
        """Cancel its sweep, ask it to exit, terminate it if it does not at once."""
        w, self.process = self.process, None
        if w is None:
            return
        self._latest.value = -1
        if w.is_alive():
            try:
                self._jobs.put(None)
            except (OSError, ValueError):
                pass
            w.join(0.5)
            if w.is_alive():
                w.terminate()
                w.join(1.0)
        self._close_queues()


__all__ = ["PARENT_CHECK_S", "SweepJob", "SweepWorker", "serve"]
