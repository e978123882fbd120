"""Episode returns per params version, tallied from the simulator's ``State`` messages.

The agent's status, ``pamcts watch`` and the demo's summary use it, so that a user sees how well the
agent does before and after each change. An episode counts for the params version in force when it
ends (the ``params_version`` of its last state): an episode that spans a change counts for the new one.
The agent's α and iterations are filed under the true params version of the latest state seen when it
decided (the agent's own version numbers are the detector's estimate numbers).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

ROLLING = 20  # episodes in the rolling mean


@dataclass
class VersionTally:
    """The finished episodes of one params version."""

    returns: list[float] = field(default_factory=list)
    recent: deque = field(default_factory=lambda: deque(maxlen=ROLLING))
    alpha: float | None = None  # the agent's α for this version, where the tally knows it
    iterations: list[int] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        n = len(self.returns)
        mean = sum(self.returns) / n if n else None
        se = None
        if n > 1:
            var = sum((r - mean) ** 2 for r in self.returns) / (n - 1)
            se = (var / n) ** 0.5
        out: dict[str, Any] = {"episodes": n, "mean_return": mean, "stderr": se,
                               "rolling_mean": sum(self.recent) / len(self.recent) if self.recent else None}
        if self.alpha is not None:
            out["alpha"] = self.alpha
        if self.iterations:
            out["mean_iterations"] = sum(self.iterations) / len(self.iterations)
        return out


class EpisodeTally:
    """Accumulates rewards per episode and files each finished episode under its params version."""

    def __init__(self, max_versions: int = 64) -> None:
        self.versions: dict[int, VersionTally] = {}
        self.max_versions = max_versions
        self._episode: int | None = None
        self._total = 0.0
        self._last: tuple[int, int] | None = None
        self._now = 0  # the params version of the latest state

    def _version(self, v: int) -> VersionTally:
        if v not in self.versions:
            if len(self.versions) >= self.max_versions:  # bounded: the oldest version goes
                del self.versions[min(self.versions)]
            self.versions[v] = VersionTally()
        return self.versions[v]

    def observe(self, state: Any) -> tuple[int, float] | None:
        """Take one ``State``; returns ``(version, return)`` when it ends an episode, else None."""
        key = (state.episode, state.step)
        if self._last is not None and key <= self._last:
            return None  # a duplicate or a replay
        self._last = key
        self._now = state.params_version
        if state.episode != self._episode:
            self._episode, self._total = state.episode, 0.0
        if state.step > 0:
            self._total += float(state.reward)
        if not (state.terminated or state.truncated):
            return None
        tally = self._version(state.params_version)
        tally.returns.append(self._total)
        tally.recent.append(self._total)
        return state.params_version, self._total

    def decided(self, alpha: float, iterations: int) -> None:
        """Note a decision of the agent (under the true params version of the latest state)."""
        tally = self._version(self._now)
        tally.alpha = alpha
        tally.iterations.append(iterations)
        if len(tally.iterations) > 10_000:
            del tally.iterations[:5_000]

    def summary(self) -> dict[str, dict[str, Any]]:
        """``{str(version): {episodes, mean_return, stderr, rolling_mean[, alpha, mean_iterations]}}``."""
        return {str(v): t.summary() for v, t in sorted(self.versions.items())}

    def line(self, version: int) -> str:
        """One line for a console: the version's episodes, mean ± s.e. and rolling mean."""
        s = self.versions[version].summary()
        se = f" ± {s['stderr']:.3f}" if s["stderr"] is not None else ""
        return (f"v{version}: {s['episodes']} episodes, mean return {s['mean_return']:.3f}{se}, "
                f"last {min(ROLLING, s['episodes'])}: {s['rolling_mean']:.3f}")


#: Decisions a :class:`LatencyWindow` keeps.
LATENCY_WINDOW = 1000


class LatencyWindow:
    """Decision times of the last :data:`LATENCY_WINDOW` decisions: their median and 99th percentile (ms)."""

    def __init__(self, size: int = LATENCY_WINDOW) -> None:
        self.times: deque[float] = deque(maxlen=size)

    def add(self, ms: float) -> None:
        self.times.append(float(ms))

    def percentiles(self) -> dict[str, float | None]:
        """``{"decision_ms_p50": …, "decision_ms_p99": …}`` (None before the first decision; nearest rank)."""
        if not self.times:
            return {"decision_ms_p50": None, "decision_ms_p99": None}
        ordered = sorted(self.times)
        n = len(ordered)
        return {"decision_ms_p50": ordered[(n - 1) // 2], "decision_ms_p99": ordered[min(n - 1, -(-99 * n // 100) - 1)]}

    def line(self) -> str:
        """``decision ms p50 X, p99 Y (last N)`` for a console."""
        p = self.percentiles()
        if p["decision_ms_p50"] is None:
            return "no decisions"
        return f"decision ms p50 {p['decision_ms_p50']:.2f}, p99 {p['decision_ms_p99']:.2f} (last {len(self.times)})"


__all__ = ["LATENCY_WINDOW", "ROLLING", "EpisodeTally", "LatencyWindow", "VersionTally"]
