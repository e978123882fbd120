"""The simulator node: runs the gymnasium world of one environment and talks over Zenoh.

Publishes every state (``sim/state``) and the true parameters (``sim/params``, on start and on every
change); applies the agent's decisions (``agent/decision``); applies a :class:`ChangeCommand`
(``control/change``) at the next step boundary; starts a new episode after termination.

A drifting world (``drift``: ``KEY=RATE[@N]`` / ``KEY=walk:SD[@N]``, :mod:`agent.worlds.drift`) moves
its parameters at the start of every step (or every N steps) and publishes them with a new version each
time; a new episode starts from the params in force at the start of the last one (NS-Gym's reset), or
with ``drift_persist`` goes on from where the drift is.

An NS-Gym world (``nsgym``: a scenario of :data:`agent.worlds.nsgym.SCENARIOS`) runs NS-Gym's own env:
its schedulers move the parameters, and each value they move to is published with a new version after
the step it governed. Changes cannot be injected into it.

Modes: **realtime** — a fixed tick of ``period_ms``; the action for step k must arrive before tick
k+1, otherwise the fallback action is applied and a deadline miss counted; when the simulator itself
was descheduled past a tick it re-anchors its schedule (an *overrun*, counted apart) instead of firing
a burst of ticks nobody could answer. **lockstep** — waits for
each decision (up to ``lockstep_timeout_s``), for experiments.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

from agent.envs import get as get_env
from agent.envs.spec import step_limit
from agent.models import ParamError
from agent.nodes.persist import StateFile
from agent.nodes.runtime import NodeCore, StartupError
from agent.worlds.drift import DriftSchedule, parse_drift
from agent.worlds.nsgym import NSGymWorld, scenario
from schemas import keys
from schemas.messages import ChangeCommand, ChangeOutcome, Decision, State, TrueParams
from schemas.wire import CONTENT_TYPE, encode

log = logging.getLogger("pamcts.simulator")

#: Sequence numbers are wall-clock milliseconds at most; one more than a day ahead is hostile or broken.
FUTURE_MS = 86_400_000


class SimulatorNode:
    """The world loop. ``serve(stop)`` returns when ``stop`` is set or ``episodes`` have finished."""

    def __init__(self, env: str, run: str, session: Any, *, mode: str = "realtime", period_ms: float = 50.0,
                 episodes: int | None = None, seed: int = 0, sets: dict[str, str] | None = None,
                 lockstep_timeout_s: float = 10.0, fallback_action: int = 0,
                 wait_for_agent_s: float = 0.0, drift: list[str] | tuple[str, ...] = (),
                 drift_persist: bool = False, nsgym: str | None = None, nsgym_level: str = "full",
                 max_steps: int | None = None, state_dir: str | None = None) -> None:
        if mode not in ("realtime", "lockstep"):
            raise ParamError("mode", f"{mode!r}; accepted: realtime, lockstep")
        if not 1.0 <= period_ms <= 60_000:
            raise ParamError("period_ms", f"{period_ms!r} is outside the accepted range [1, 60000]")
        self.env, self.run, self.mode = env, run, mode
        self.period_s = period_ms / 1000.0
        self.episodes, self.seed = episodes, seed
        self.lockstep_timeout_s = lockstep_timeout_s
        self.spec = get_env(env)
        self.sets = dict(sets or {})
        self.nsgym = nsgym
        if nsgym is not None:
            if max_steps is not None:
                raise ParamError("max_steps", f"the NS-Gym scenario {nsgym!r} ends its episodes at its own limit")
            self.world: Any = self._nsgym_world(nsgym, nsgym_level, drift)
            self.params = self.world.params
        self.version, self.last_change_seq, injected = 0, -1, {}
        self.state = None if state_dir is None else self._state_file(state_dir)
        if nsgym is None:
            kept = self.state.load() if self.state is not None else None
            if kept is not None:
                self.sets, self.version, self.last_change_seq, injected = self._resume(kept)
            self.params = self.spec.make_params(self.sets)
            self.world = self.spec.make_world(self.params, max_steps)
        rules = parse_drift(self.spec, drift)
        self.drift = DriftSchedule(self.spec, rules, seed) if rules else None
        self.drift_persist = drift_persist
        self._episode_sets, self._injected = dict(self.sets), injected  # a drifting episode starts from these
        self.model = self.spec.make_model(self.params)
        self.max_steps = step_limit(self.world, self.model.max_steps)  # on every state: the agent plans for it
        self.n_actions = self.model.n_actions
        self.act_dim = getattr(self.model, "act_dim", None)  # a box action's dimensions (None: discrete)
        self.fallback_action: Any = (fallback_action if self.act_dim is None  # a box action: its box's centre
                                     else [float(v) for v in (self.model.low + self.model.high) / 2.0])
        self.wait_for_agent_s = wait_for_agent_s
        self.core = NodeCore("simulator", run, session)
        self.cv = threading.Condition()
        self.decision: Decision | None = None
        self.pending: list[ChangeCommand] = []
        self.last_change: ChangeOutcome | None = None  # reported in the status reply: inject prints the reason
        self.episode = 0
        self.applied = 0
        self.misses = 0
        self.overruns = 0
        self.core.subscribe(keys.decision(run), Decision, self._on_decision)
        self.core.subscribe(keys.change(run), ChangeCommand, self._on_change)
        # the params in force for whoever joins late (a recorder, a dashboard): a reply on sim/params
        self._params_q = session.declare_queryable(keys.true_params(run), self._answer_params)
        self._update_status()
        self.core.watch_peers()
        self.core.ready()

    def _state_file(self, state_dir: str) -> StateFile:
        if self.nsgym is not None:
            raise ParamError("state_dir", f"the NS-Gym world {self.nsgym!r} moves its own parameters: nothing is kept")
        return StateFile(state_dir, "simulator", self.run)

    def _resume(self, kept: dict[str, Any]) -> tuple[dict[str, str], int, int, dict[str, str]]:
        """``(sets, version, last change seq, injected sets)`` from the state file (StartupError naming it where it
        belongs to another env or holds params the spec refuses)."""
        path = self.state.path
        if kept.get("env") != self.env:
            raise StartupError(f"state_dir: {path} holds env {kept.get('env')!r}, this simulator runs {self.env}; "
                               "give another --state-dir or remove the file")
        try:
            sets = {str(k): str(v) for k, v in dict(kept["sets"]).items()}
            self.spec.make_params(sets)
            version, seq = int(kept["version"]), int(kept["last_change_seq"])
            injected = {str(k): str(v) for k, v in dict(kept.get("injected", {})).items()}
        except (KeyError, TypeError, ValueError, ParamError) as e:
            raise StartupError(f"state_dir: {path} does not hold a simulator's state ({e}); remove it") from None
        if sets != self.sets:
            log.warning("simulator: resumed from %s: params version %d %s (the flags said %s)", path, version, sets,
                        self.sets)
        else:
            log.info("simulator: resumed from %s: params version %d", path, version)
        return sets, version, seq, injected

    def _keep(self, durable: bool) -> None:
        """Write the params in force, their version and the last change seq to the state file (if any)."""
        if self.state is not None:
            self.state.save({"env": self.env, "run": self.run, "sets": self.sets, "version": self.version,
                             "last_change_seq": self.last_change_seq, "injected": self._injected,
                             "params": self.params.to_dict()}, durable)

    def _nsgym_world(self, name: str, level: str, drift: Any) -> NSGymWorld:
        """The NS-Gym world of scenario ``name``; ParamError naming the option that does not fit it."""
        sc = scenario(name)
        if sc.env != self.env:
            raise ParamError("env", f"the NS-Gym scenario {name!r} is {sc.env}, not {self.env}")
        if self.sets:
            raise ParamError("set", f"the NS-Gym scenario {name!r} starts from its own parameters ({sc.summary})")
        if drift:
            raise ParamError("drift", f"the NS-Gym scenario {name!r} drifts by NS-Gym's own schedulers")
        self.sets = dict(sc.sets)
        return NSGymWorld(self.spec, sc, level)

    def _follow_world(self) -> None:
        """An NS-Gym world: publish the params its schedulers moved to (a new version)."""
        if self.nsgym is not None and self.world.params != self.params:
            self._set_params(self.sets, self.world.params)

    # -- Zenoh callbacks: validate, hand over, return -------------------------------------------
    def _on_decision(self, d: Decision) -> None:
        with self.cv:
            ep, k = self.episode, self.world.t
            problem = self._bad_action(d.action)
            if problem:
                self.core.reject("bad-action", problem)
            elif d.episode != ep or d.step < k:
                self.core.reject("stale-decision", f"decision for episode {d.episode} step {d.step}; now {ep}/{k}")
            elif d.step > k:
                self.core.reject("unknown-step", f"decision for step {d.step}, which does not exist yet ({k})")
            else:
                self.decision = d
                self.cv.notify_all()

    def _bad_action(self, action: Any) -> str | None:
        """Why ``action`` cannot be applied here (None: it can): an index past the actions, or a box action of the
        wrong kind or size (the world clips its values into the box)."""
        if self.act_dim is None:
            return f"action {action} for {self.n_actions} actions" if isinstance(action, list) or \
                action >= self.n_actions else None
        if not isinstance(action, list) or len(action) != self.act_dim or not all(math.isfinite(v) for v in action):
            return f"action {action}: {self.spec.name} takes {self.act_dim} finite floats"
        return None

    def _refuse_change(self, c: ChangeCommand, reason: str, detail: str) -> None:
        self.core.reject(reason, detail)
        with self.cv:
            self.last_change = ChangeOutcome(seq=c.seq, applied=False, reason=detail[:1024])
        self._update_status()

    def _on_change(self, c: ChangeCommand) -> None:
        log.info("simulator: change #%d received: %s", c.seq, c.set)
        if c.env != self.env:
            self._refuse_change(c, "wrong-env", f"env: change for {c.env}, this world is {self.env}")
            return
        if self.nsgym is not None:
            self._refuse_change(c, "nsgym-world", f"set: the NS-Gym world {self.nsgym!r} moves its parameters "
                                                  "by its own schedulers")
            return
        if c.seq > time.time() * 1000 + FUTURE_MS:
            self._refuse_change(c, "future-seq", f"seq: {c.seq} is more than a day ahead of this clock")
            return
        with self.cv:
            last, newer = self.last_change_seq, c.seq > self.last_change_seq
            if newer:
                self.last_change_seq = c.seq
                self.pending.append(c)
        if not newer:
            self._refuse_change(c, "old-seq", f"seq: {c.seq} is not above the last change's seq {last}")

    # -- the loop -------------------------------------------------------------------------------
    def _update_status(self) -> None:
        with self.core.lock:
            self.core.status_fields = {"decisions": self.applied, "deadline_misses": self.misses,
                                       "overruns": self.overruns, "params": self.params.to_dict(),
                                       "params_version": self.version, "period_ms": self.period_s * 1000.0,
                                       "mode": self.mode, "last_change": self.last_change}

    def _true_params(self) -> TrueParams:
        return TrueParams(run=self.run, env=self.env, params=self.params.to_dict(), version=self.version,
                          wall_time=time.time())

    def _publish_params(self) -> None:
        self.core.publish(keys.true_params(self.run), self._true_params())

    def _answer_params(self, query: Any) -> None:
        try:
            query.reply(keys.true_params(self.run), encode(self._true_params()), encoding=CONTENT_TYPE)
        except Exception as e:  # a query that went away: nothing to answer
            log.debug("simulator: params query not answered: %s", e)

    def _publish_state(self, reward: float, terminated: bool, truncated: bool, action: int | None,
                       late: bool = False) -> None:
        self.core.publish(keys.state(self.run), State(
            run=self.run, episode=self.episode, step=self.world.t, max_steps=self.max_steps, env=self.env,
            observation=self.spec.wire.encode_observation(self.model, self.world), action=action,
            snapshot=self.spec.snapshot(self.model, self.world),
            params_version=self.version, late=late,
            reward=reward, terminated=terminated, truncated=truncated, wall_time=time.time()))

    def _apply_changes(self) -> None:
        with self.cv:
            pending, self.pending = self.pending, []
        for c in pending:
            self._apply_change(c)
        if pending:
            self._keep(durable=True)

    def _apply_change(self, c: ChangeCommand) -> None:
        try:
            self.spec.check_change(dict(c.set))
            sets = self.spec.merge_sets(self.sets, dict(c.set))
            params = self.spec.make_params(sets)
        except ParamError as e:  # valid alone, invalid combined with the sets in force
            self.core.reject("validation", f"change {c.seq}: {e}")
            with self.cv:
                self.last_change = ChangeOutcome(seq=c.seq, applied=False, reason=f"set.{e}"[:1024])
            return
        self._injected = self.spec.merge_sets(self._injected, dict(c.set))
        self._set_params(sets, params)
        with self.cv:
            self.last_change = ChangeOutcome(seq=c.seq, applied=True)

    def _set_params(self, sets: dict[str, str], params: Any) -> None:
        """Put ``params`` in force (a new version), published at once."""
        self.sets, self.params = sets, params
        with self.cv:
            self.world.set_params(params)
        self.model = self.spec.make_model(params)
        self.version += 1
        self._keep(durable=False)  # a change's _apply_changes makes it durable; a drift's moves every step
        self._publish_params()

    def _apply_drift(self) -> None:
        """Move the drifting keys due at the start of this step; a value the spec refuses keeps the old one."""
        moved = self.drift.step(self.world.t) if self.drift is not None else {}
        if not moved:
            return
        try:
            sets = self.spec.merge_sets(self.sets, moved)
            params = self.spec.make_params(sets)
        except ParamError as e:
            self.core.reject("drift-refused", str(e))
            return
        self._set_params(sets, params)

    def _restart_drift(self) -> None:
        """A new episode of a drifting world: the params at the last episode's start, injected changes kept
        (persistent: the drift goes on)."""
        if self.drift_persist and self.episode > 0:
            return
        sets = self.spec.merge_sets(self._episode_sets, self._injected)
        if sets != self.sets:
            self._set_params(sets, self.spec.make_params(sets))
        self._episode_sets, self._injected = dict(sets), {}
        self.drift.start_episode(self.params, self.episode)

    def _take_action(self, deadline: float) -> tuple[int, bool]:
        """``(action, late)``: the decision for the current step if it arrives by ``deadline``, else
        ``(fallback, True)``."""
        with self.cv:
            k = self.world.t
            while not (self.decision and self.decision.episode == self.episode and self.decision.step == k):
                left = deadline - time.monotonic()
                if left <= 0:
                    self.misses += 1
                    return self.fallback_action, True
                self.cv.wait(left)
            action = self.decision.action
            self.decision = None
            self.applied += 1
            return action, False

    def _reset(self) -> None:
        if self.drift is not None:
            self._restart_drift()
        with self.cv:
            self.world.reset(self.seed + self.episode)
            self.decision = None
        self._follow_world()
        self._publish_state(0.0, False, False, None)

    def agent_alive(self) -> bool:
        """Whether an agent's liveliness token is visible."""
        try:
            return any(r.ok is not None for r in self.core.session.liveliness().get(
                keys.alive(self.run, "agent"), timeout=0.5))
        except Exception:
            return False

    def serve(self, stop: threading.Event) -> dict[str, Any]:
        """Run episodes until ``stop`` or ``episodes`` are done; returns a summary."""
        end = time.monotonic() + self.wait_for_agent_s  # start the clock once an agent is there
        while self.wait_for_agent_s > 0 and time.monotonic() < end and not stop.is_set() and not self.agent_alive():
            stop.wait(0.1)
        self._publish_params()
        self._reset()
        returns, total = [], 0.0
        next_tick = time.monotonic()
        while not stop.is_set():
            if self.mode == "realtime":
                next_tick += self.period_s
                now = time.monotonic()
                if next_tick < now + 0.2 * self.period_s:
                    # The simulator itself was descheduled past this tick: re-anchor the schedule. Catching
                    # up would fire a burst of ticks no agent could answer (each a "miss", each a fallback
                    # action); a late tick is the simulator's overrun, counted apart.
                    self.overruns += 1
                    next_tick = now + self.period_s
                action, late = self._take_action(next_tick)
                sleep = next_tick - time.monotonic()  # the step happens on the tick
                if sleep > 0:
                    stop.wait(sleep)
            else:
                action, late = self._take_action(time.monotonic() + self.lockstep_timeout_s)
            self._apply_changes()
            self._apply_drift()
            with self.cv:
                _, r, term, trunc = self.world.step(action)
            self._follow_world()
            total += r
            self._publish_state(r, term, trunc, action, late)
            self._update_status()
            if term or trunc:
                returns.append(total)
                total = 0.0
                with self.cv:
                    self.episode += 1
                if self.episodes is not None and self.episode >= self.episodes:
                    break
                self._reset()
                next_tick = time.monotonic()
        return {"episodes": len(returns), "returns": returns, "decisions": self.applied,
                "deadline_misses": self.misses, "overruns": self.overruns, "rejected": dict(self.core.rejected)}

    def close(self) -> None:
        try:
            self._params_q.undeclare()
        except Exception:  # the session closed first
            pass
        self.core.close()
