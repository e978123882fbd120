"""The agent daemon: a PA-MCTS decision for every state, within its budget, over Zenoh.

* Decides on the **latest** state only (a one-slot mailbox; superseded states are dropped and
  counted; a duplicate or replay of a state no newer than the latest one is rejected, ``old-state``,
  and so is an observation the planner cannot use, ``bad-state``), publishes a :class:`Decision`
  for each; always on time — if the search has nothing at the deadline the decision is greedy on
  the stale Q.
* On a newer :class:`ParamEstimate` it swaps in a model of the new params value (versioned) and
  hands a quick low-iteration α sweep (:func:`agent.alpha.select_alpha`) to a **persistent sweep
  worker**: one process, spawned at start (forking after a Zenoh session deadlocks) at idle priority
  and warmed up (imports, numba compilation, the stale Q) before the agent declares itself ready, so
  decisions go on with the current α and a change costs only the sweep. When the sweep ends, α
  switches and :class:`AlphaSelected` is published; a newer change cancels a running sweep (a shared
  job number, polled between the sweep's episodes) and the worker takes the newest job. Parameters
  that drift (an estimate every step) swap the model every time but sweep again only when the
  :class:`SweepOptions` re-sweep rule allows it (:mod:`agent.nodes.resweep`). A worker
  that dies is respawned (and the job in flight handed to the new one). The sweep's seed comes from
  the run seed and the params values (:func:`agent.seeding.sweep_seed`), so the same change gives the same α.
  Where the env's preset fixes α (``Preset.alpha``: 0 on the tabular envs) and none is given, there is
  no sweep and no worker: every change keeps that α and publishes it (``sweep_ms`` 0, no scores);
  ``alpha="auto"`` sweeps anyway.
* On start it asks the detector's latest-value queryable for the current estimate, so a restarted
  agent recovers the parameters.
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
import os
import queue
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

from agent.alpha import DEFAULT_MAX_EPISODES, check_racing, check_score
from agent.envs import EnvSpec
from agent.envs import get as get_env
from agent.envs.spec import Preset
from agent.models import ParamError
from agent.nodes.episodes import EpisodeTally
from agent.nodes.resweep import check_resweep, resweep_due
from agent.nodes.runtime import NodeCore, StartupError, query_status
from agent.pamcts import Planner
from agent.planner import SearchChoice, build_search, choose_search
from agent.policies.stale import stale_q
from agent.search.types import Budget
from agent.seeding import decision_seed, params_key, sweep_seed
from schemas import keys
from schemas.messages import AlphaSelected, Decision, ParamEstimate, State
from schemas.wire import WireError, decode

log = logging.getLogger("pamcts.agent")
#: How often an idle sweep worker checks that the agent that started it is still there (seconds).
PARENT_CHECK_S = 1.0


@dataclass(frozen=True)
class SweepOptions:
    """The daemon's α sweep: grid, iterations per decision, episodes per round, horizon, time cap."""

    grid: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(11))
    iterations: int = 25
    episodes: int = 4
    horizon: int = 100
    time_budget_s: float = 30.0
    racing: float | None = None  # z of the racing sweep (None: successive halving); see agent.alpha
    max_episodes: int = DEFAULT_MAX_EPISODES
    score: str | None = None  # see agent.alpha.SCORES; None: the env's preset
    searches: int | None = None  # with score "tables": searches per reachable cell (None: adaptive rounds)
    ties: str | None = None  # how α it cannot tell apart are picked (agent.alpha.TIE_RULES); None: the preset's
    backup: str = "mean"  # the swept search (the decisions' own, afresh at every decision): see agent.planner
    gamma: float | None = None
    leaf: str = "bound"
    resweep_s: float = 0.0  # drift: at least this long after the last sweep started before the next one
    resweep_move: float = 0.0  # drift: the params moved at least this far from the last sweep's (resweep.distance)

    def __post_init__(self) -> None:
        # checked here, at start-up: the sweep itself runs in a child process, where an error is only logged
        check_racing(self.racing, self.episodes, self.max_episodes)
        if self.score is not None:
            check_score(self.score, None, self.racing, self.searches)
        check_resweep(self.resweep_s, self.resweep_move)

    def for_preset(self, best: Preset, choice: SearchChoice) -> SweepOptions:
        """These options with what the preset ``best`` sets (its grid, iterations, episodes, horizon; its
        score where none is given) and the decisions' search ``choice``."""
        return replace(self, score=self.score or best.sweep_score, backup=choice.backup, gamma=choice.gamma,
                       leaf=choice.leaf, ties=self.ties or best.sweep_ties,
                       grid=best.sweep_grid or self.grid, iterations=best.sweep_iterations or self.iterations,
                       episodes=best.sweep_episodes or self.episodes, horizon=best.sweep_horizon or self.horizon)


def fixed_alpha(best: Preset, alpha: float | str | None) -> float | None:
    """The α a daemon keeps on every change without sweeping: the preset's where none is given (None: α is
    swept; a given number is only the starting α; ``"auto"`` always sweeps). ParamError for another string."""
    if isinstance(alpha, str) and alpha != "auto" or isinstance(alpha, float | int) and not 0.0 <= alpha <= 1.0:
        raise ParamError("alpha", f"{alpha!r}: expected a number in [0, 1] or 'auto'")
    return best.alpha if alpha is None else None


def model_state(spec: EnvSpec, model: Any, msg: State) -> Any:
    """The planning state the simulator's observation (or snapshot) stands for; ValueError when it cannot be one."""
    return spec.decode(model, msg.observation, msg.step, msg.snapshot)


def _sweep(spec: EnvSpec, params: dict, options: SweepOptions, seed: int, checkpoint: str | None,
           qs: dict[str, Any], cancelled: Any, max_steps: int | None = None) -> Any:
    """One α sweep on the model of ``params`` for episodes of ``max_steps`` (None: the model's own limit; the
    stale Q of its problem cached in ``qs``)."""
    from agent.alpha import select_alpha

    values = spec.params_from_dict(params)
    search = build_search(spec, values, SearchChoice(backup=options.backup, gamma=options.gamma, leaf=options.leaf),
                          max_steps=max_steps)
    search.warm_up()
    key = params_key(spec.stationary_params(values))
    if key not in qs:
        qs[key] = stale_q(spec.name, checkpoint=checkpoint, params=values)
    return select_alpha(search, qs[key], grid=options.grid, iterations=options.iterations,
                        episodes=options.episodes, horizon=options.horizon, time_budget_s=options.time_budget_s,
                        seed=seed, racing=options.racing, max_episodes=options.max_episodes, score=options.score,
                        searches=options.searches, cancelled=cancelled, ties=options.ties)


def _sweep_worker(env: str, params: dict, options: SweepOptions, checkpoint: str | None, jobs: Any, out: Any,
                  latest: Any, ready: Any) -> None:
    """The persistent sweep process. Warms up (imports, numba compilation, the stale Q, one tiny sweep
    on ``params``), sets the flag ``ready`` to 1, then serves ``(job, version, params, seed, max_steps)`` jobs from
    ``jobs``: the
    newest only (``latest.value`` is the number of the newest job; an older one is skipped, and a
    running sweep is cancelled when it changes), putting ``(version, result dict)`` on ``out``.
    ``None`` ends it."""
    from agent.nodes.realtime import background_priority

    parent = os.getppid()  # the agent, before a warm-up it may not live through
    background_priority()  # the decision loop (and the other nodes) always come first on a shared core
    spec = get_env(env)
    qs: dict[str, Any] = {}
    tiny = replace(options, grid=(0.0, 1.0), iterations=2, horizon=5, time_budget_s=5.0,
                   searches=None if options.searches is None else 2)
    _sweep(spec, params, tiny, 0, checkpoint, qs, None)  # compiles what the real sweeps will run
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
        n, version, job_params, seed, max_steps = job
        if n != latest.value:
            continue  # superseded while it waited: a newer job follows in the queue
        try:
            res = _sweep(spec, job_params, options, seed, checkpoint, qs, lambda n=n: latest.value != n, max_steps)
        except Exception:  # logged here; the agent keeps its α (a crash would only repeat on the respawned worker)
            if n != latest.value:  # cancelled by a newer job before any of its episodes ended: not a failure
                continue
            log.exception("agent: the α sweep for params version %d failed", version)
            out.put((version, None))
            continue
        if not res.cancelled and n == latest.value:
            out.put((version, res.to_dict()))


def _not_newer(s: State, ref: State | None) -> bool:
    """Whether ``s`` is a duplicate or a replay of something no newer than ``ref``: an earlier or equal
    (episode, step) *and* an earlier or equal simulator wall time. (Either alone is not enough: a
    restarted simulator starts again at episode 0, and wall clocks are the simulator's own.)"""
    return ref is not None and (s.episode, s.step) <= (ref.episode, ref.step) and s.wall_time <= ref.wall_time


class AgentDaemon:
    """The decision loop of one run. ``serve(stop)`` returns when ``stop`` is set."""

    def __init__(self, env: str, run: str, session: Any, *, budget_ms: float = 20.0, period_ms: float | None = None,
                 alpha: float | str | None = None, sweep: SweepOptions | None = SweepOptions(), seed: int = 0,
                 recover_timeout_s: float = 1.0, checkpoint: str | None = None,
                 sets: dict[str, str] | None = None, preset: str = "best", iteration_cap: int | None = None) -> None:
        """``alpha``: None, the preset's α (``Preset.alpha``), kept on every change with no sweep, where the
        preset has one; else (and with ``"auto"``) 1 on the params the stale Q was learned on and the
        sweep's on others; a number: the starting α, swept again on changes. ``sweep``: how α is swept
        on changes (None: never); ``preset``: the search and the sweep's score (agent.envs.Preset);
        ``iteration_cap``: a decision's search stops after this many iterations (None: the preset's; 0: none)."""
        self.spec = get_env(env)
        if not self.spec.plannable_from_wire:
            raise StartupError(f"env: the daemon cannot plan {env} from the wire observation (its spec has no "
                               "decode_observation or decode_snapshot: the planning state is not carried on the wire)")
        self.choice = choose_search(self.spec, preset, iteration_cap=iteration_cap)
        #: the α kept on every change (None: swept); see :func:`fixed_alpha`
        self.fixed_alpha = fixed_alpha(self.spec.preset(preset), alpha)
        if self.fixed_alpha is not None:
            alpha, sweep = self.fixed_alpha, None
        elif alpha == "auto":
            alpha = None
        if sweep is not None:  # the env is known now: "tables" needs a tabular one (a ParamError naming score)
            sweep = sweep.for_preset(self.spec.preset(preset), self.choice)
            check_score(sweep.score, self.spec.tabular, sweep.racing, sweep.searches)
        if period_ms is not None and budget_ms >= period_ms:
            raise StartupError(f"budget_ms: {budget_ms} must be below the simulator's period ({period_ms} ms)")
        sim = query_status(session, run, "simulator", 0.5)  # the simulator publishes its period: check against it
        if sim is not None and sim.period_ms is not None and budget_ms >= sim.period_ms:
            raise StartupError(f"budget_ms: {budget_ms} must be below the simulator's period ({sim.period_ms:g} ms, "
                               f"{sim.mode}) of run {run!r}")
        import sys

        # The search runs in this thread and Zenoh's callbacks in others: hand the GIL over quickly
        # (the default 5 ms switch interval would sit inside a 20 ms budget).
        sys.setswitchinterval(0.0005)
        self.env, self.run, self.seed = env, run, seed
        self.budget = Budget(ms=budget_ms)
        self.budget_ms = budget_ms  # as configured; self.budget is clamped below a shorter simulator period
        self.checkpoint = checkpoint
        self.max_steps: int | None = None  # the episodes' step limit, from the simulator's states (None: the model's)
        self.params, self.version = self.spec.make_params(sets), 0
        # CheckpointError for a missing / corrupt / wrong file, or one that does not fit the problem
        self.q = stale_q(env, checkpoint=checkpoint, params=self.params)
        self.chosen: dict[str, float] = {}  # params (their JSON) -> the α chosen for them
        self.alpha = self._start_alpha(alpha)
        self.sweep_options = sweep
        self.tally = EpisodeTally()
        self.core = NodeCore("agent", run, session)
        self.planner = self._planner(self.params)
        self.cv = threading.Condition()
        self.latest: State | None = None  # the one-slot mailbox
        self.taken: State | None = None  # the state last taken from it
        self.new_estimate: ParamEstimate | None = None
        self.decided = self.dropped = self.misses = 0
        self._ctx = mp.get_context("spawn")
        self._worker: Any = None  # the persistent sweep process (see _sweep_worker)
        self._job: tuple | None = None  # the sweep job in flight: handed again to a respawned worker
        self._sweep_started = 0.0
        self._swept: dict | None = None  # the params of the last sweep started (the re-sweep rule's reference)
        self._resweep_pending = False
        self.worker_respawns = 0
        if sweep is not None:
            self._latest_job = self._ctx.Value("q", 0, lock=False)  # the newest job's number: older ones cancel
            self._spawn_worker()  # it warms up while the rest of the start-up runs
        self.core.subscribe(keys.state(run), State, self._on_state)
        self.core.subscribe(keys.estimate(run), ParamEstimate, self._on_estimate)
        self._recover(recover_timeout_s)
        self._status()
        self.core.watch_peers(self._on_peer)  # a simulator that appears later (or restarts) has its period checked
        if sweep is not None:
            self._await_worker()
            if alpha is None and params_key(self.params) not in self.chosen:
                self._start_sweep()  # α at start: the sweep on the starting params (until then α = 1)
        self.core.ready()

    def _on_peer(self, node: str, alive: bool) -> None:
        if node == "simulator" and alive:  # on a Zenoh thread: the status query runs in a thread of its own
            threading.Thread(target=self._check_period, name="agent-period-check", daemon=True).start()

    def _check_period(self) -> None:
        """Clamp the budget below the period of a simulator that appeared after start (with a warning); the
        configured budget again when the period allows it."""
        try:
            sim = query_status(self.core.session, self.run, "simulator", 2.0)
        except Exception:  # the session closed meanwhile
            return
        if sim is None or sim.period_ms is None:
            return
        ms = self.budget_ms if self.budget_ms < sim.period_ms else 0.5 * sim.period_ms
        if ms != self.budget.ms:
            if ms < self.budget_ms:
                log.warning("agent: budget_ms %g is not below the simulator's period (%g ms): clamped to %g ms",
                            self.budget_ms, sim.period_ms, ms)
            else:
                log.warning("agent: simulator period %g ms: budget back to %g ms", sim.period_ms, ms)
            self.budget = Budget(ms=ms)  # one assignment: the next decision uses it

    def _start_alpha(self, alpha: float | None) -> float:
        """The α to start with: the one given, else 1 (the stale policy alone) on the params its Q was
        learned on — the choice stored for them — and 1 until the start-up sweep ends on others."""
        if alpha is not None:
            return float(alpha)
        if self.params == self.spec.stationary_params(self.params):
            self.chosen[params_key(self.params)] = 1.0
        return 1.0

    def _planner(self, params: Any, same_problem: bool = False) -> Planner:
        """The planner on ``params``' model: the current search re-bound to it where ``same_problem`` (the
        same map, so the same tables' shape; CartPole's physics) and the search can, else a new search.
        Re-binding costs ~1 ms where a new Bellman search on the gymnasium cliff costs 17-38 ms, which an
        estimate every step would add to every decision; the re-bound search decides as a fresh one."""
        search = self._rebound(params) if same_problem else None
        if search is None:
            search = build_search(self.spec, params, self.choice, max_steps=self.max_steps)
            search.warm_up()
        return Planner(search, self.q, self.alpha, iteration_cap=self.choice.iteration_cap)

    def _rebound(self, params: Any) -> Any:
        """The current search re-bound exactly to ``params``' model, or None where it cannot be."""
        search = self.planner.search
        if not hasattr(search, "rebind"):
            return None
        try:
            search.rebind(self.spec.make_model(params, self.max_steps), exact=True)
        except (TypeError, ValueError):
            return None
        return search

    # -- callbacks ------------------------------------------------------------------------------
    def _on_state(self, s: State) -> None:
        if s.env != self.env:
            self.core.reject("wrong-env", f"state of {s.env}")
            return
        try:  # checked here, so that a state the planner cannot use never displaces a good one
            model_state(self.spec, self.planner.search.model, s)
            limit = self.planner.search.model.max_steps if s.max_steps is None else s.max_steps
            if s.step > limit:  # no world of this env gets there: a forged far-future step
                raise ValueError(f"step {s.step} is beyond the episode limit {limit}")
        except ValueError as err:
            self.core.reject("bad-state", str(err))
            return
        with self.cv:
            self.tally.observe(s)
            ref = next((r for r in (self.latest, self.taken) if _not_newer(s, r)), None)
            if ref is None:
                if self.latest is not None:
                    self.dropped += 1  # superseded before it was decided
                self.latest = s
                self.cv.notify_all()
        if ref is not None:  # a duplicate or a replay: deciding it would delay (or displace) the newest state
            self.core.reject("old-state", f"state {s.episode}/{s.step} is not newer than {ref.episode}/{ref.step}")

    def _on_estimate(self, e: ParamEstimate) -> None:
        if e.env != self.env:
            self.core.reject("wrong-env", f"estimate for {e.env}")
            return
        if e.seq > time.time() * 1000 + 86_400_000:
            self.core.reject("future-seq", f"estimate seq {e.seq} is more than a day ahead of this clock")
            return
        with self.cv:
            newest = self.new_estimate.seq if self.new_estimate is not None else self.version
            if e.seq == newest and (self.new_estimate is None or self.new_estimate == e):
                return  # the same estimate again (start-up query and publication overlap): idempotent
            if e.seq <= newest:
                self.core.reject("old-seq", f"estimate seq {e.seq} ≤ {newest}")
                return
            self.new_estimate = e
            self.cv.notify_all()

    def _recover(self, timeout_s: float) -> None:
        """Ask the detector for its latest estimate (a restarted agent gets the current parameters)."""
        try:
            replies = list(self.core.session.get(keys.estimate(self.run), timeout=timeout_s))
        except Exception as e:
            log.warning("agent: latest-estimate query failed: %s", e)
            return
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                self._on_estimate(decode(ParamEstimate, reply.ok.payload.to_bytes()))
            except WireError as e:
                self.core.reject(e.reason, f"latest estimate: {e.detail}")

    # -- loop -----------------------------------------------------------------------------------
    def _status(self) -> None:
        with self.core.lock:
            self.core.status_fields = {"decisions": self.decided, "deadline_misses": self.misses,
                                       "params": self.params.to_dict(), "params_version": self.version,
                                       "alpha": self.alpha, "returns_by_version": self.tally.summary()}
            self.core.rejected["dropped-stale-state"] = self.dropped

    def _apply_estimate(self, e: ParamEstimate) -> None:
        try:
            params = self.spec.params_from_dict(e.params)
            same_problem = self.spec.stationary_params(params) == self.spec.stationary_params(self.params)
            if not same_problem:
                # another problem (a map the agent was not started with): the stale Q of that problem
                self.q = stale_q(self.env, checkpoint=self.checkpoint, params=params)
        except (ParamError, ValueError) as err:  # a CheckpointError is a ValueError
            self.core.reject("validation", str(err))
            return
        self.params, self.version = params, e.seq
        # one assignment: the next decision uses the new model
        self.planner = self._planner(params, same_problem)
        log.info("agent: params version %d: %s", e.seq, params.to_dict())
        known = self.fixed_alpha if self.fixed_alpha is not None else self.chosen.get(params_key(params))
        if known is not None:  # these exact params have an α already: no sweep (a running one is cancelled)
            if self.sweep_options is not None:
                self._latest_job.value += 1
                self._job = None
                self._swept, self._resweep_pending = params.to_dict(), False
            self._set_alpha(known, e.seq, None, 0.0)
        else:
            self._maybe_sweep()

    def _maybe_sweep(self) -> None:
        """Sweep α for the params in force if the re-sweep rule allows it now; held back by its interval
        only, it is tried again from the loop."""
        if self.sweep_options is None:
            return
        elapsed = time.perf_counter() - self._sweep_started
        due, wait = resweep_due(self.sweep_options, self.params.to_dict(), self._swept, elapsed)
        self._resweep_pending = wait
        if due:
            self._start_sweep()

    # -- the sweep worker -----------------------------------------------------------------------
    def _spawn_worker(self) -> None:
        """Start the sweep process (fresh queues: a killed process may have left one half-written)."""
        self._jobs: Any = self._ctx.Queue()
        self._results: Any = self._ctx.Queue()
        self._worker_ready = self._ctx.Value("b", 0, lock=False)  # set to 1 by the worker once warm
        self._worker = self._ctx.Process(target=_sweep_worker, daemon=True, name="pamcts-sweep", args=(
            self.env, self.params.to_dict(), self.sweep_options, self.checkpoint, self._jobs, self._results,
            self._latest_job, self._worker_ready))
        self._worker.start()
        self._worker_spawned = time.monotonic()
        if self._job is not None:
            self._jobs.put(self._job)

    def _await_worker(self, timeout_s: float = 300.0) -> None:
        """Wait for the sweep worker's warm-up; StartupError if it exits during it."""
        end = time.monotonic() + timeout_s
        while not self._worker_ready.value:
            time.sleep(0.05)
            if not self._worker.is_alive():
                raise StartupError(f"sweep: the α-sweep worker exited (code {self._worker.exitcode}) during its "
                                   "warm-up; its error is above")
            if time.monotonic() > end:
                log.warning("agent: the α-sweep worker is not warm after %.0f s; going on", timeout_s)
                return
        log.info("agent: α-sweep worker ready (pid %d)", self._worker.pid)

    def _start_sweep(self) -> None:
        """Hand the sweep of the params now in force to the worker; a running sweep is cancelled."""
        params = self.params.to_dict()
        n = self._latest_job.value + 1
        self._job = (n, self.version, params, sweep_seed(self.seed, params), self.max_steps)
        self._swept = params
        self._latest_job.value = n  # before the job is queued: the running sweep sees it and stops
        self._sweep_started = time.perf_counter()
        self._jobs.put(self._job)

    def _stop_sweep(self) -> None:
        """End the sweep worker: cancel its sweep, ask it to exit, terminate it if it does not at once."""
        w, self._worker = self._worker, None
        if w is None:
            return
        self._latest_job.value = -1
        if w.is_alive():
            try:
                self._jobs.put(None)
            except (OSError, ValueError):
                pass
            w.join(0.5)
            if w.is_alive():
                w.terminate()
                w.join(1.0)
        for q in (self._jobs, self._results):
            q.cancel_join_thread()
            q.close()

    def _check_worker(self) -> None:
        """Respawn a sweep worker that died (killed, out of memory); the job in flight goes to the new one."""
        if self._worker is None or self._worker.is_alive() or time.monotonic() - self._worker_spawned < 2.0:
            return  # (at most one respawn every 2 s: a worker that cannot start does not spin)
        log.warning("agent: the α-sweep worker (pid %s) exited with code %s; respawning it",
                    self._worker.pid, self._worker.exitcode)
        for q in (self._jobs, self._results):
            q.cancel_join_thread()
            q.close()
        self.worker_respawns += 1
        self._spawn_worker()

    def _poll_sweep(self) -> None:
        if self._worker is None:
            return
        self._check_worker()
        try:
            version, res = self._results.get_nowait()
        except queue.Empty:
            return
        if self._job is None or version != self._job[1]:
            return  # a sweep superseded by a newer one
        job, self._job = self._job, None
        if res is None:
            log.warning("agent: no α for params version %d (the sweep failed); α stays %s", version, self.alpha)
            return
        # stored for the params swept (drift: the model may have moved on since, by less than the re-sweep rule's move)
        self.chosen[params_key(job[2])] = float(res["alpha"])
        self._set_alpha(float(res["alpha"]), version, res, (time.perf_counter() - self._sweep_started) * 1e3)
        log.info("agent: α = %s after the sweep for version %d", self.alpha, version)

    def _set_alpha(self, alpha: float, version: int, res: dict | None, sweep_ms: float) -> None:
        """Put ``alpha`` in force and publish it (``res``: the sweep's result; None: the α stored for these
        params, no sweep ran)."""
        self.alpha = alpha
        self.planner.alpha = alpha
        res = res or {"scores": {}, "stderr": {}, "episodes": {}, "iterations": 0}
        self.core.publish(keys.alpha(self.run), AlphaSelected(
            run=self.run, alpha=alpha, scores=res["scores"],
            stderr={a: float(se) for a, se in res["stderr"].items() if math.isfinite(se)},
            episodes={a: int(n) for a, n in res["episodes"].items()},
            sweep_ms=sweep_ms, iterations_per_decision=res["iterations"], params_version=version))

    def _adopt_limit(self, max_steps: int | None) -> None:
        """Plan for the step limit the simulator's states carry: a new search when it is not the planner's."""
        if max_steps is None or max_steps == self.planner.search.model.max_steps:
            return
        log.info("agent: the episodes end after %d steps: the search plans for them", max_steps)
        self.max_steps = max_steps
        planner = self._planner(self.params)
        planner.alpha = self.planner.alpha
        self.planner = planner
        if self.sweep_options is not None:  # α chosen for another limit: swept again for this one
            self.chosen.clear()
            self._start_sweep()

    def decide(self, s: State) -> Decision:
        self._adopt_limit(s.max_steps)
        state = model_state(self.spec, self.planner.search.model, s)
        d = self.planner.decide(state, s.step, self.budget, seed=decision_seed(self.seed, s.episode, s.step))
        g = [None if x != x else float(x) for x in d.g]  # NaN (unvisited) -> None
        return Decision(run=self.run, episode=s.episode, step=s.step, action=d.action, alpha=d.alpha,
                        q_values=None if d.q is None else [float(x) for x in d.q], g_values=g,
                        iterations=d.iterations, decision_ms=d.decision_ms, deadline_met=d.deadline_met,
                        params_version=self.version)

    def serve(self, stop: threading.Event) -> dict[str, Any]:
        while not stop.is_set():
            with self.cv:
                if self.latest is None and self.new_estimate is None:
                    self.cv.wait(0.05 if self._job is None else 0.005)  # a sweep's result is picked up at once
                s, self.latest = self.latest, None
                if s is not None:
                    self.taken = s
                e, self.new_estimate = self.new_estimate, None
            if e is not None:
                self._apply_estimate(e)
            self._poll_sweep()
            if self._resweep_pending:
                self._maybe_sweep()
            if s is None or s.terminated or s.truncated:
                continue
            try:
                d = self.decide(s)
            except ValueError as err:
                self.core.reject("bad-state", str(err))
                continue
            self.core.publish(keys.decision(self.run), d)
            with self.cv:
                self.tally.decided(d.alpha, d.iterations)
            self.decided += 1
            self.misses += not d.deadline_met
            self._status()
        return {"decisions": self.decided, "dropped": self.dropped, "deadline_misses": self.misses,
                "alpha": self.alpha, "params_version": self.version, "returns_by_version": self.tally.summary()}

    def close(self) -> None:
        self._stop_sweep()
        self.core.close()
