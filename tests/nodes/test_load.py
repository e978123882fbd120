"""Short versions of the load benchmarks (``benchmarks/deadlines.py``, ``benchmarks/flood.py``): the real
nodes as processes on 127.0.0.1 free ports, real Zenoh sessions, multicast scouting off.

Asserts counts and "no crash / still deciding" only: no timing thresholds (the machines are loaded).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import deadlines  # noqa: E402
import flood  # noqa: E402
import loadkit  # noqa: E402

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes


@pytest.mark.slow
def test_deadlines_under_flood_and_sweep_load(tmp_path: Path) -> None:
    r = deadlines.measure(decisions=100, budget_ms=20.0, period_ms=100.0, flood_rate=100.0, out=tmp_path,
                          run="load-deadlines", sample_s=1.0)
    assert r["crashes"] == {} and not r["stalled"], r["crashes"]
    assert set(r["exit_codes"].values()) == {0}, r["exit_codes"]
    assert r["decisions"] >= 100
    # every state the simulator published was decided, dropped as superseded (counted) or needed no decision
    assert r["every_state_accounted"], (r["states"], r["decided_states"], r["dropped_stale_states"],
                                        r["terminal_states"], r["overtaken_by_replays"])
    assert r["duplicate_decisions"] == 0  # replayed states are never decided twice
    agent = r["rejected"]["agent"]
    for reason in ("decode", "empty", "not-a-map", "schema-version", "wrong-kind", "validation", "oversized",
                   "wrong-env", "bad-state", "old-state"):
        assert agent.get(reason, 0) > 0, (reason, agent)
    assert r["flood_sent"]["total"] > 0
    assert r["sweep"]["changes_injected"] >= 1 and r["sweep"]["estimates"] >= 1  # an α sweep was triggered
    assert r["sweep"]["fraction_running"] > 0
    saved = json.loads((tmp_path / "deadlines.json").read_text())
    for field in ("decisions", "deadline_misses", "decision_ms", "e2e_ms", "dropped_stale_states", "rejected",
                  "rss_mb", "sweep", "flood_sent", "figures"):
        assert field in saved, field
    for part in ("p50", "p99", "max"):
        assert saved["decision_ms"][part] is not None and saved["e2e_ms"][part] is not None
    assert saved["deadline_misses"]["agent"] is not None and saved["deadline_misses"]["simulator"] is not None
    assert saved["rss_mb"]["agent"]["start"] > 0 and saved["rss_mb"]["agent"]["max"] >= saved["rss_mb"]["agent"]["end"]
    assert all(Path(p).stat().st_size > 0 for p in saved["figures"])
    assert (tmp_path / "deadlines_decisions.csv").read_text().count("\n") == r["decisions"] + 1


@pytest.mark.slow
def test_burst_decides_on_the_latest_state_and_drops_the_rest(tmp_path: Path) -> None:
    r = deadlines.measure_burst(burst_s=4.0, interval_ms=2.0, budget_ms=20.0, out=tmp_path, run="load-burst",
                                figures=False)
    assert r["crashes"] == {}
    assert r["dropped_stale_states"] > 0
    assert r["decisions"] < r["published"] / 2  # states came faster than decisions
    assert r["every_state_accounted"]  # decided + dropped == published
    assert r["decisions_strictly_increasing"]  # never an older state after a newer one
    assert r["last_state_decided"]  # once the burst stops, the newest state is the one decided
    assert r["rejected"] == {}


@pytest.mark.slow
def test_flood_of_hostile_messages_crashes_nothing(tmp_path: Path) -> None:
    r = flood.measure(env="frozenlake", baseline_s=2.0, flood_s=5.0, recovery_s=2.0, rate=500.0, out=tmp_path,
                      run="load-flood", figures=False, settle_s=0.0)
    assert r["crashes"] == {}, r["crashes"]
    assert set(r["exit_codes"].values()) == {0}, r["exit_codes"]
    tried = r["messages_tried"]
    assert tried["total"] > 1000 and not tried["errors"]
    assert set(tried["by_key"]) == set(loadkit.KEY_NAMES)
    assert r["decisions_per_s"]["during"] > 0 and r["decisions_per_s"]["after"] > 0  # still deciding
    during = r["rejected_during_flood"]
    for node, reasons in {"agent": ("decode", "empty", "validation", "oversized", "bad-state", "old-state"),
                          "simulator": ("decode", "validation", "unknown-step", "bad-action", "future-seq",
                                        "old-seq", "wrong-env"),
                          "detector": ("decode", "validation", "wrong-env", "old-seq")}.items():
        for reason in reasons:
            assert during[node].get(reason, 0) > 0, (node, reason, during[node])
    after = r["change_after_flood"]  # the flood left nothing behind: a real change still goes through
    assert after["applied_by_simulator"] and after["estimate_published"] and after["agent_updated"], after
