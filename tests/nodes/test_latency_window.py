"""The agent's decision-time percentiles (agent.nodes.episodes.LatencyWindow)."""

from __future__ import annotations

from agent.nodes.episodes import LatencyWindow


def test_percentiles_are_nearest_rank_over_the_last_decisions() -> None:
    w = LatencyWindow(size=100)
    assert w.percentiles() == {"decision_ms_p50": None, "decision_ms_p99": None} and w.line() == "no decisions"
    for ms in range(1, 201):  # only the last 100 (101..200) are kept
        w.add(float(ms))
    assert w.percentiles() == {"decision_ms_p50": 150.0, "decision_ms_p99": 199.0}
    assert w.line() == "decision ms p50 150.00, p99 199.00 (last 100)"
