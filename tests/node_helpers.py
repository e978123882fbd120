"""What the node tests share beyond :mod:`agent.nodes.harness`: a small α sweep, the test as a lockstep agent,
the α selections and decisions of a run collected, and the CLI run as a subprocess."""

from __future__ import annotations

import subprocess
import sys
import threading
from types import MappingProxyType

from schemas import keys
from schemas.messages import AlphaSelected, Decision, ParamEstimate, State, TrueParams
from schemas.wire import decode, encode

#: An α sweep that takes well under a second: three α, a few short episodes.
SMALL_SWEEP = MappingProxyType({"grid": (0.0, 0.5, 1.0), "iterations": 5, "episodes": 2, "horizon": 20,
                                "time_budget_s": 20.0})


def collect_alphas_and_decisions(session, run: str) -> tuple[list, list]:
    """Lists that ``session``'s subscribers fill with every ``AlphaSelected`` and ``Decision`` of ``run``."""
    alphas: list = []
    decisions: list = []
    for key, kind, into in ((keys.alpha(run), AlphaSelected, alphas), (keys.decision(run), Decision, decisions)):
        session.declare_subscriber(key, lambda s, k=kind, out=into: out.append(decode(k, s.payload.to_bytes())))
    return alphas, decisions


def cli_run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """``python -m agent.cli ARGS`` to its end, output captured."""
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True, timeout=timeout)


class LockstepAgent:
    """The test as the agent of a lockstep run: keeps the simulator's ``TrueParams`` (by version), its
    ``State`` messages and the detector's estimates, and answers a state with a decision."""

    def __init__(self, session, run: str) -> None:
        self.session, self.run = session, run
        self.true: dict[int, dict] = {}
        self.states: list[State] = []
        self.estimates: list[ParamEstimate] = []
        self.cv = threading.Condition()

        def keep(cls, add):
            def cb(sample) -> None:
                msg = decode(cls, sample.payload.to_bytes())
                with self.cv:
                    add(msg)
                    self.cv.notify_all()
            return cb

        session.declare_subscriber(keys.true_params(run),
                                   keep(TrueParams, lambda m: self.true.update({m.version: m.params})))
        session.declare_subscriber(keys.state(run), keep(State, self.states.append))
        session.declare_subscriber(keys.estimate(run), keep(ParamEstimate, self.estimates.append))

    def state(self, n: int, with_estimate: bool = False, timeout: float = 10.0) -> State:
        """The ``n``-th state (0-based) once it (and, ``with_estimate``, the ``n``-th estimate) arrived."""
        with self.cv:
            assert self.cv.wait_for(lambda: len(self.states) > n and (not with_estimate or len(self.estimates) > n),
                                    timeout), "no state" + (" or estimate" if with_estimate else "")
            return self.states[n]

    def answer(self, s: State, action: int, n_actions: int) -> None:
        """Decide ``action`` for ``s`` unless it ends its episode."""
        if not (s.terminated or s.truncated):
            self.session.put(keys.decision(self.run), encode(Decision(
                run=self.run, episode=s.episode, step=s.step, action=action, alpha=0.0, g_values=[0.0] * n_actions,
                iterations=0, decision_ms=0.0, deadline_met=True, params_version=s.params_version)))
