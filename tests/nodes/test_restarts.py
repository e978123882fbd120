"""kill -9 of each node during a run, then a restart: the system resumes by itself."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from restarts import measure  # noqa: E402

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes


@pytest.mark.slow
def test_each_node_killed_and_restarted_resumes() -> None:
    r = measure("frozenlake", run="restart-test")
    assert r["agent"]["kill_to_liveliness_delete_s"] is not None  # the others notice through liveliness
    assert r["agent"]["recovered_estimate"], r  # the change injected while it was down is in force
    assert r["agent"]["params"]["slip"][0] == 0.8
    assert r["agent"]["ready_to_first_decision_s"] is not None and r["agent"]["ready_to_first_decision_s"] < 5
    assert r["detector"]["ready_to_agent_updated_s"] is not None
    assert r["simulator"]["new_episode"] and r["simulator"]["ready_to_first_decision_s"] < 5


@pytest.mark.slow
def test_no_operator_change_is_lost_when_each_node_is_killed_with_a_state_dir() -> None:
    """One round of benchmarks/restarts.py --cycles (the 20-round run is in results/restart_cycles.json)."""
    from restarts import cycles

    r = cycles(1, run="cycles-test")
    assert r["failures"] == [] and r["lost"] == {"simulator": 0, "detector": 0, "agent": 0}, r
    assert r["resweeps"] == 0  # the restarted agent took up its α
