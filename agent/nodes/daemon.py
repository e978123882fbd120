"""The agent daemon: a PA-MCTS decision for every state, within its budget, over Zenoh.

* Decides on the **latest** state only (a one-slot mailbox; superseded states are dropped and
  counted; a duplicate or replay of a state no newer than the latest one is rejected, ``old-state``,
  and so is an observation the planner cannot use, ``bad-state``), publishes a :class:`Decision`
  for each; always on time — if the search has nothing at the deadline the decision is greedy on
  the stale Q.
* What to plan on is the library's :class:`~agent.online.OnlineAgent`: on a newer :class:`ParamEstimate`
  it swaps in a model of the new params value (versioned) and asks for an α sweep, which the daemon hands
  to its persistent sweep worker (:mod:`agent.nodes.sweep_worker`), so decisions go on with the current α
  and a change costs only the sweep. When the sweep ends, α switches and :class:`AlphaSelected` is
  published; a newer change cancels a running sweep. Parameters that drift (an estimate every step) swap
  the model every time but sweep again only when the re-sweep rule (:class:`~agent.online.ResweepRule`)
  allows it. The sweep's seed comes from the run seed and the params values
  (:func:`agent.seeding.sweep_seed`), so the same change gives the same α. Where the env's preset fixes α
  (``Preset.alpha``: 0 on the tabular envs) and none is given, there is no sweep and no worker: every
  change keeps that α and publishes it (``sweep_ms`` 0, no scores); ``alpha="auto"`` sweeps anyway.
* On start it asks the detector's latest-value queryable for the current estimate, so a restarted
  agent recovers the parameters.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from agent.alpha import SweepConfig
from agent.envs import EnvSpec
from agent.envs import get as get_env
from agent.envs.spec import Preset
from agent.models import ParamError
from agent.nodes.episodes import EpisodeTally, LatencyWindow
from agent.nodes.persist import StateFile
from agent.nodes.runtime import NodeCore, StartupError, query_status
from agent.nodes.sweep_worker import SweepWorker
from agent.online import EVERY_CHANGE, OnlineAgent, ResweepRule, SweepRequest
from agent.pamcts import Planner
from agent.planner import choose_search
from agent.search.types import Budget
from schemas import keys
from schemas.messages import AlphaSelected, Decision, ParamEstimate, State
from schemas.wire import WireError, decode

log = logging.getLogger("pamcts.agent")
#: The daemon's own sweep options beneath the preset's (:meth:`SweepConfig.for_preset`): a smaller grid and
#: shorter episodes than a command-line sweep, capped at 30 s, so that α follows a change quickly.
DAEMON_SWEEP = MappingProxyType({"grid": tuple(round(0.1 * i, 1) for i in range(11)), "iterations": 25,
                                 "episodes": 4, "horizon": 100, "time_budget_s": 30.0})
#: No sweep option given: the preset's, then :data:`DAEMON_SWEEP`.
PRESET_SWEEP: Mapping[str, Any] = MappingProxyType({})


def daemon_sweep(preset: Preset, given: Mapping[str, Any] | None = None) -> SweepConfig:
    """The daemon's :class:`SweepConfig`: the options ``given``, then the preset's, then :data:`DAEMON_SWEEP`
    (a bad or unknown option raises :class:`ParamError` naming it, at start-up: the sweep itself runs in the
    worker process, where an error is only logged)."""
    return SweepConfig.for_preset(preset, DAEMON_SWEEP, **dict(given or {}))


def warm(env: str, preset: str = "best") -> None:
    """Compile (or load from numba's disk cache) what an agent of ``env`` with the daemon's defaults runs: its
    search and stale Q (as :class:`AgentDaemon` builds them) and, where α is swept, a tiny sweep in line (as the
    sweep worker warms up). ``pamcts warm`` runs it for every environment at an install or an image build."""
    from agent.online import SearchCache, StaleQCache, run_sweep

    spec = get_env(env)
    best = spec.preset(preset)
    fixed = fixed_alpha(best, None)
    config = None if fixed is not None else daemon_sweep(best)
    online = OnlineAgent(spec, choose_search(spec, preset), params=spec.make_params({}), fixed_alpha=fixed,
                         sweep=config)
    if config is not None:
        warm_up = SweepRequest(0, online.params.to_dict(), 0, None, online.sweep_choice, config).warm_up()
        run_sweep(spec, warm_up, StaleQCache(spec)(online.params), SearchCache(spec))


def fixed_alpha(best: Preset, alpha: float | str | None) -> float | None:
    """The α a daemon keeps on every change without sweeping: the preset's where none is given (None: α is
    swept; a given number is only the starting α; ``"auto"`` always sweeps). ParamError for another string."""
    if isinstance(alpha, str) and alpha != "auto" or isinstance(alpha, float | int) and not 0.0 <= alpha <= 1.0:
        raise ParamError("alpha", f"{alpha!r}: expected a number in [0, 1] or 'auto'")
    return best.alpha if alpha is None else None


def model_state(spec: EnvSpec, model: Any, msg: State) -> Any:
    """The planning state the simulator's observation (or snapshot) stands for; ValueError when it cannot be one."""
    return spec.decode(model, msg.observation, msg.step, msg.snapshot)


def _not_newer(s: State, ref: State | None) -> bool:
    """Whether ``s`` is a duplicate or a replay of something no newer than ``ref``: an earlier or equal
    (episode, step) *and* an earlier or equal simulator wall time. (Either alone is not enough: a
    restarted simulator starts again at episode 0, and wall clocks are the simulator's own.)"""
    return ref is not None and (s.episode, s.step) <= (ref.episode, ref.step) and s.wall_time <= ref.wall_time



def wire_values(d: Any) -> tuple[int | list[float], list[float] | None, list[float | None]]:
    """A decision's action, stale Q and Ḡ as the wire's ``Decision`` carries them: per action (NaN, unvisited, as
    None), or for a box action (``d.candidates``) its floats and the values of the chosen candidate alone."""
    if d.candidates is None:
        return d.action, None if d.q is None else [float(x) for x in d.q], [None if x != x else float(x) for x in d.g]
    action = [float(x) for x in d.action]
    if len(d.candidates) == 0:  # the stale policy alone: no candidate was valued
        return action, None, []
    k = int(np.argmax(d.alpha * d.q + (1.0 - d.alpha) * d.g))
    return action, [float(d.q[k])], [float(d.g[k])]

class AgentDaemon:
    """The decision loop of one run. ``serve(stop)`` returns when ``stop`` is set."""

    def __init__(self, env: str, run: str, session: Any, *, budget_ms: float = 20.0, period_ms: float | None = None,
                 alpha: float | str | None = None, sweep: Mapping[str, Any] | None = PRESET_SWEEP,
                 resweep: ResweepRule = EVERY_CHANGE, seed: int = 0, recover_timeout_s: float = 1.0,
                 checkpoint: str | None = None, sets: dict[str, str] | None = None, preset: str = "best",
                 iteration_cap: int | None = None, state_dir: str | None = None) -> None:
        """``alpha``: None, the preset's α (``Preset.alpha``), kept on every change with no sweep, where the
        preset has one; else (and with ``"auto"``) 1 on the params the stale Q was learned on and the
        sweep's on others; a number: the starting α, swept again on changes. ``sweep``: the α-sweep options
        given (:class:`SweepConfig` fields; :func:`daemon_sweep` fills the rest; None: never sweep);
        ``resweep``: when drifting params are swept again; ``preset``: the search and the sweep's score
        (agent.envs.Preset); ``iteration_cap``: a decision's search stops after this many iterations (None:
        the preset's; 0: none); ``state_dir``: the α chosen per params is kept there and taken up on a restart
        (:mod:`agent.nodes.persist`)."""
        self.spec = get_env(env)
        if not self.spec.plannable_from_wire:
            raise StartupError(f"env: the daemon cannot plan {env} from the wire observation (its spec has no "
                               "decode_observation or decode_snapshot: the planning state is not carried on the wire)")
        choice = choose_search(self.spec, preset, iteration_cap=iteration_cap)
        fixed = fixed_alpha(self.spec.preset(preset), alpha)  # the α kept on every change (None: swept)
        config = None
        if fixed is None and sweep is not None:  # the env is known now: "tables" needs a tabular one
            config = daemon_sweep(self.spec.preset(preset), sweep)
            config.resolved(self.spec.make_model())  # a ParamError naming the score it cannot take
        self._check_budget(session, run, budget_ms, period_ms)
        import sys

        # The search runs in this thread and Zenoh's callbacks in others: hand the GIL over quickly
        # (the default 5 ms switch interval would sit inside a 20 ms budget).
        sys.setswitchinterval(0.0005)
        self.env, self.run, self.seed = env, run, seed
        self.budget = Budget(ms=budget_ms)
        self.budget_ms = budget_ms  # as configured; self.budget is clamped below a shorter simulator period
        start = None if alpha == "auto" else alpha
        # CheckpointError for a missing / corrupt / wrong file, or one that does not fit the problem
        self.online = OnlineAgent(self.spec, choice, params=self.spec.make_params(sets), alpha=start,
                                  fixed_alpha=fixed, sweep=config, resweep=resweep, seed=seed, checkpoint=checkpoint)
        self.state = None if state_dir is None else StateFile(state_dir, "agent", run)
        self._resume()
        self.tally = EpisodeTally()
        self.latency = LatencyWindow()
        self._latency = self.latency.percentiles()  # as of the last status update that computed them
        self.core = NodeCore("agent", run, session)
        self.cv = threading.Condition()
        self.latest: State | None = None  # the one-slot mailbox
        self.taken: State | None = None  # the state last taken from it
        self.new_estimate: ParamEstimate | None = None
        self.estimate_seq = 0  # the seq of the estimate planned with: estimates are ordered by it
        self.decided = self.dropped = self.misses = 0
        self.worker: SweepWorker | None = None  # the persistent sweep process
        if config is not None:  # it warms up while the rest of the start-up runs
            warm = SweepRequest(0, self.online.params.to_dict(), 0, None, self.online.sweep_choice, config)
            self.worker = SweepWorker(env, warm, checkpoint)
        self.core.subscribe(keys.state(run), State, self._on_state)
        self.core.subscribe(keys.estimate(run), ParamEstimate, self._on_estimate)
        self._recover(recover_timeout_s)
        self._status()
        self.core.watch_peers(self._on_peer)  # a simulator that appears later (or restarts) has its period checked
        if self.worker is not None:
            self.worker.await_ready()
            if start is None and self.online.known_alpha() is None:
                self._submit(self.online.due_sweep())  # α at start: the sweep on the starting params (until then α = 1)
        self.core.ready()

    def _resume(self) -> None:
        """Take up the α the state file keeps per params (StartupError where it belongs to another env)."""
        kept = self.state.load() if self.state is not None else None
        if kept is None:
            return
        if kept.get("env") != self.env:
            raise StartupError(f"state_dir: {self.state.path} holds env {kept.get('env')!r}, this agent plans "
                               f"{self.env}; give another --state-dir or remove the file")
        try:
            chosen, max_steps = dict(kept["chosen"]), kept.get("max_steps")
            known = self.online.take_up(chosen, None if max_steps is None else int(max_steps))
        except (KeyError, TypeError, ValueError) as e:
            raise StartupError(f"state_dir: {self.state.path} does not hold an agent's state ({e}); "
                               "remove it") from None
        log.info("agent: resumed %d α from %s%s", len(chosen), self.state.path,
                 "" if known is None else f"; α = {known} for the params in force")

    def _keep(self) -> None:
        """Write the α chosen per params (and the step limit they were chosen for) to the state file, if any."""
        if self.state is not None:
            self.state.save({"env": self.env, "run": self.run, "max_steps": self.online.max_steps,
                             "chosen": dict(self.online.chosen)})

    @staticmethod
    def _check_budget(session: Any, run: str, budget_ms: float, period_ms: float | None) -> None:
        """StartupError unless the budget is below the simulator's period (given, or published by it)."""
        if period_ms is not None and budget_ms >= period_ms:
            raise StartupError(f"budget_ms: {budget_ms} must be below the simulator's period ({period_ms} ms)")
        sim = query_status(session, run, "simulator", 0.5)  # the simulator publishes its period: check against it
        if sim is not None and sim.period_ms is not None and budget_ms >= sim.period_ms:
            raise StartupError(f"budget_ms: {budget_ms} must be below the simulator's period ({sim.period_ms:g} ms, "
                               f"{sim.mode}) of run {run!r}")

    # -- what the online agent holds --------------------------------------------------------------
    @property
    def alpha(self) -> float:
        return self.online.alpha

    @property
    def params(self) -> Any:
        return self.online.params

    @property
    def version(self) -> int:
        return self.online.version

    @property
    def planner(self) -> Planner:
        return self.online.planner

    @property
    def q(self) -> Any:
        return self.online.q

    @property
    def max_steps(self) -> int | None:
        """The episodes' step limit, from the simulator's states (None: the model's own)."""
        return self.online.max_steps

    @property
    def fixed_alpha(self) -> float | None:
        """The α kept on every change (None: swept); see :func:`fixed_alpha`."""
        return self.online.fixed_alpha

    @property
    def worker_respawns(self) -> int:
        return 0 if self.worker is None else self.worker.respawns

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

    # -- callbacks ------------------------------------------------------------------------------
    def _on_state(self, s: State) -> None:
        if s.env != self.env:
            self.core.reject("wrong-env", f"state of {s.env}")
            return
        try:  # checked here, so that a state the planner cannot use never displaces a good one
            model_state(self.spec, self.online.model, s)
            limit = self.online.model.max_steps if s.max_steps is None else s.max_steps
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
            newest = self.new_estimate.seq if self.new_estimate is not None else self.estimate_seq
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
        if self.decided % 10 == 0:  # the percentiles sort the window: not after every decision
            self._latency = self.latency.percentiles()
        with self.core.lock:
            self.core.status_fields = {"decisions": self.decided, "deadline_misses": self.misses,
                                       "params": self.params.to_dict(), "params_version": self.version,
                                       "estimate_seq": self.estimate_seq or None,
                                       "alpha": self.alpha, "returns_by_version": self.tally.summary(),
                                       **self._latency}
            self.core.rejected["dropped-stale-state"] = self.dropped

    def _apply_estimate(self, e: ParamEstimate) -> None:
        version = e.version  # the simulator's, shown everywhere (ParamEstimate.version)
        try:
            params = self.spec.params_from_dict(e.params)
            # the next decision uses the new model (another problem: that problem's stale Q)
            request = self.online.set_params(params, version)
        except (ParamError, ValueError) as err:  # a CheckpointError is a ValueError
            self.core.reject("validation", str(err))
            return
        self.estimate_seq = e.seq
        log.info("agent: params version %d (estimate #%d): %s", version, e.seq, params.to_dict())
        if request is not None:
            self._submit(request)
            return
        known = self.online.known_alpha()
        if known is not None:  # these exact params have an α already: no sweep (a running one is cancelled)
            if self.worker is not None:
                self.worker.cancel()
            self._publish_alpha(known, version, None, 0.0)

    def _submit(self, request: SweepRequest | None) -> None:
        if request is not None and self.worker is not None:
            self.worker.submit(request)

    def _poll_sweep(self) -> None:
        if self.worker is None:
            return
        if self.online.waiting:  # held back by the re-sweep rule's interval: due now?
            self._submit(self.online.due_sweep())
        got = self.worker.poll()
        if got is None:
            return
        request, res = got
        ms = (time.perf_counter() - self.online.sweep_started) * 1e3
        # stored for the params swept (drift: the model may have moved on since, by less than the re-sweep rule's move)
        alpha = self.online.alpha_selected(request, res)
        if alpha is None:
            if res is None:
                log.warning("agent: no α for params version %d (the sweep failed); α stays %s", request.version,
                            self.alpha)
            return
        self._publish_alpha(alpha, request.version, res, ms)
        self._keep()
        log.info("agent: α = %s after the sweep for version %d", alpha, request.version)

    def _publish_alpha(self, alpha: float, version: int, res: dict | None, sweep_ms: float) -> None:
        """Publish ``alpha``, in force (``res``: the sweep's result; None: the α stored for these params, no
        sweep ran)."""
        res = res or {"scores": {}, "stderr": {}, "episodes": {}, "iterations": 0}
        self.core.publish(keys.alpha(self.run), AlphaSelected(
            run=self.run, alpha=alpha, scores=res["scores"],
            stderr={a: float(se) for a, se in res["stderr"].items() if math.isfinite(se)},
            episodes={a: int(n) for a, n in res["episodes"].items()},
            sweep_ms=sweep_ms, iterations_per_decision=res["iterations"], params_version=version))

    def decide(self, s: State) -> Decision:
        if s.max_steps is not None and s.max_steps != self.online.model.max_steps:
            log.info("agent: the episodes end after %d steps: the search plans for them", s.max_steps)
            self._submit(self.online.set_limit(s.max_steps))  # α chosen for another limit: swept again
        state = model_state(self.spec, self.online.model, s)
        d = self.online.decide(state, s.episode, s.step, self.budget)
        action, q, g = wire_values(d)
        return Decision(run=self.run, episode=s.episode, step=s.step, action=action, alpha=d.alpha, q_values=q,
                        g_values=g, iterations=d.iterations, decision_ms=d.decision_ms, deadline_met=d.deadline_met,
                        params_version=self.version, estimate_seq=self.estimate_seq or None)

    def serve(self, stop: threading.Event) -> dict[str, Any]:
        while not stop.is_set():
            with self.cv:
                if self.latest is None and self.new_estimate is None:
                    in_flight = self.worker is not None and self.worker.job is not None
                    self.cv.wait(0.005 if in_flight else 0.05)  # a sweep's result is picked up at once
                s, self.latest = self.latest, None
                if s is not None:
                    self.taken = s
                e, self.new_estimate = self.new_estimate, None
            if e is not None:
                self._apply_estimate(e)
            self._poll_sweep()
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
            self.latency.add(d.decision_ms)
            self._status()
        return {"decisions": self.decided, "dropped": self.dropped, "deadline_misses": self.misses,
                **self.latency.percentiles(), "alpha": self.alpha, "params_version": self.version,
                "returns_by_version": self.tally.summary()}

    def close(self) -> None:
        if self.worker is not None:
            self.worker.stop()
            self.worker = None
        self.core.close()
