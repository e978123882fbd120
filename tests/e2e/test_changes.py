"""Changes in the middle of an episode in ``evaluate``: the world changes at a step, the agent plans on the
change (and sweeps α for it) ``tell_after`` steps later, and the return is reported by phase."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import pytest

from agent.experiments.evaluate import EvalSpec, build_planner, evaluate, run_episode
from agent.models import ParamError

LAKE = EvalSpec(env="frozenlake", sets={"map": "4x4"}, method="optimal", episodes=6, seed=3, max_steps=100,
                changes=((2, {"p": "1/3"}),))


def test_phases_merge_the_changes_and_bad_changes_name_their_field() -> None:
    spec = replace(LAKE, sets={"map": "4x4", "slip": "0.8,0.1,0.1"}, changes=((2, {"p": "1/3"}), (5, {"p": "1"})))
    assert [p.sets for p in spec.phases()] == [{"map": "4x4", "slip": "0.8,0.1,0.1"}, {"map": "4x4", "p": "1/3"},
                                               {"map": "4x4", "p": "1"}]
    for changes, tell, field in ((((0, {"p": "1"}),), 0, "change_at"), (((3, {"p": "1"}), (3, {"p": "0.5"})), 0,
                                 "change_at"), (((3, {"map": "8x8"}),), 0, "map"), (((3, {}),), 0, "change"),
                                 (((3, {"p": "1"}),), -1, "tell_after")):
        with pytest.raises(ParamError) as err:
            replace(LAKE, changes=changes, tell_after=tell).validate()
        assert err.value.field == field


def test_the_world_changes_at_its_step_and_the_agent_when_told() -> None:
    planners = [build_planner(p) for p in LAKE.phases()]
    told = [run_episode(LAKE, planners, i) for i in range(6)]
    assert all(r["return"] == sum(r["phase_returns"]) and len(r["phase_returns"]) == 2 for r in told)
    # the world slips from step 2 on: the episodes are not those of the unchanged (deterministic) lake
    plain = [run_episode(replace(LAKE, changes=()), planners[0], i) for i in range(6)]
    assert [r["steps"] for r in told] != [r["steps"] for r in plain]
    # an agent never told plans for the deterministic lake in the slippery one: other moves, other episodes
    never = [run_episode(replace(LAKE, tell_after=1000), planners, i) for i in range(6)]
    assert [r["steps"] for r in never] != [r["steps"] for r in told]


def test_evaluate_reports_each_phase_the_same_whatever_the_worker_count() -> None:
    spec = replace(LAKE, method="pamcts", alpha="auto", iterations=30)
    one = evaluate(spec, workers=1, progress=False)
    two = evaluate(spec, workers=2, progress=False)
    def untimed(phases: list[dict]) -> list[dict]:  # a sweep's wall time differs between any two runs
        return [{k: v for k, v in p.items() if k != "alpha_selection"} for p in phases]

    assert one["returns"] == two["returns"] and untimed(one["phases"]) == untimed(two["phases"])
    first, after = one["phases"]
    assert first["from_step"] == 0 and after["from_step"] == 2 and after["params"]["slip"][0] == pytest.approx(1 / 3)
    assert "alpha_selection" in after and after["episodes_reaching"] <= 6  # α swept for the changed params
    assert "optimal_value" not in one  # no stationary ceiling for a changing episode


def test_the_cli_takes_changes_and_refuses_a_change_without_a_step() -> None:
    base = [sys.executable, "-m", "agent.cli", "evaluate", "--env", "cliffwalking", "--method", "mcts",
            "--iterations", "20", "--episodes", "2", "--workers", "1", "--max-steps", "40"]
    ok = subprocess.run([*base, "--change-at", "3", "--change", "p=0.3", "--tell-after", "2", "--json"],
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    res = json.loads(ok.stdout.strip().splitlines()[-1])
    assert res["tell_after"] == 2 and [p["from_step"] for p in res["phases"]] == [0, 3]
    assert res["phases"][1]["params"] == {"p": 0.3}
    bad = subprocess.run([*base, "--change", "p=0.3"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--change needs a --change-at STEP before it" in bad.stderr


DRIFT = EvalSpec(env="frozenlake", sets={"map": "4x4"}, method="pamcts", alpha=0.0, iterations=30, episodes=8,
                 seed=5, max_steps=100, drift=("p=-0.05",))


def test_drift_rules_are_checked_and_exclusive_with_changes() -> None:
    for spec, field in ((replace(DRIFT, drift=("x=1",)), "drift.x"), (replace(DRIFT, changes=LAKE.changes), "drift"),
                        (replace(DRIFT, method="optimal"), "drift")):
        with pytest.raises(ParamError) as err:
            spec.validate()
        assert err.value.field == field


def test_a_drifting_world_and_an_agent_told_each_value() -> None:
    from agent.experiments.evaluate import DriftPlanner

    planner = build_planner(DRIFT)
    assert isinstance(planner, DriftPlanner)
    told = [run_episode(DRIFT, planner, i) for i in range(8)]
    plain = [run_episode(replace(DRIFT, drift=()), build_planner(replace(DRIFT, drift=())), i) for i in range(8)]
    assert [r["steps"] for r in told] != [r["steps"] for r in plain]  # the lake slips more every step
    assert planner.online.params.slip[0] < 1.0  # the agent planned on a drifted value
    again = [run_episode(DRIFT, build_planner(DRIFT), i) for i in range(8)]
    assert [r["return"] for r in again] == [r["return"] for r in told]  # seeded
    late = build_planner(replace(DRIFT, tell_after=1000))
    run_episode(replace(DRIFT, tell_after=1000), late, 0)
    assert late.online.params.slip[0] == 1.0  # never told: still the start


def test_drift_in_evaluate_the_same_whatever_the_worker_count() -> None:
    one = evaluate(DRIFT, workers=1, progress=False)
    two = evaluate(DRIFT, workers=2, progress=False)
    assert one["returns"] == two["returns"] and one["drift"] == ["p=-0.05"] and "optimal_value" not in one
