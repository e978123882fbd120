"""The daemon on drift: a drifting simulator, the detector's drift mode and the agent's re-sweep rule over
real Zenoh sessions on 127.0.0.1 (free ports, multicast scouting off)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from node_helpers import SMALL_SWEEP, LockstepAgent, cli_run

from agent.envs import get
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams
from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import wait_for
from agent.online import ResweepRule, distance
from agent.worlds.drift import DriftSchedule, parse_drift
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import AlphaSelected, ParamEstimate, State
from schemas.wire import decode
from simulator_node.node import SimulatorNode


@pytest.mark.slow
def test_detector_follows_a_drift_step_by_step(topo) -> None:
    """Lockstep, the test as the agent: after each transition the detector's estimate equals the true
    params of that step (masspole +0.02 a step, gravity a random walk every 3 steps, restarted each episode)."""
    run = "drift1"
    sim = SimulatorNode("cartpole", run, topo.session(listen=True), mode="lockstep", seed=3, lockstep_timeout_s=1.0,
                        drift=["masspole=0.02", "gravity=walk:0.5@3"])
    det = DetectorNode("cartpole", run, topo.session(), mode="drift")
    me = LockstepAgent(topo.session(), run)
    for n in (sim, det):
        topo.start(n)
    seen = 0
    while seen < 45:  # one estimate per state (the params move every step), then the next decision
        s = me.state(seen, with_estimate=True)
        seen += 1
        me.answer(s, s.step % 2, 2)
    true, states, estimates = me.true, me.states, me.estimates
    checked = 0
    for s, e in zip(states[:seen], estimates[:seen], strict=True):
        want = true[s.params_version]
        assert e.source == "drift-estimate"
        if s.step == 0:
            assert e.params == CartPoleParams().to_dict()  # a new episode: the start params again
            continue
        if s.step == 1:  # every episode starts again from masspole 0.1 (the world restores it), +0.02 at step 0
            assert want["masspole"] == pytest.approx(0.12)
        assert e.params["masspole"] == pytest.approx(want["masspole"], rel=1e-4)
        assert e.params["gravity"] == pytest.approx(want["gravity"], abs=0.15)  # a walk step is 0.5 s.d.
        checked += 1
    assert checked >= 35 and states[seen - 1].episode >= 1  # more than one episode was checked
    assert len({true[v]["masspole"] for v in true}) > 10  # it drifted
    assert sim.version >= 40


@pytest.mark.slow
def test_agent_sweeps_alpha_only_when_the_params_moved_far_enough(topo) -> None:
    """FrozenLake 4x4, p -0.005 every step across episodes: the agent swaps its model on every estimate but
    sweeps α again only after a move of 0.1; sweeps end (AlphaSelected) instead of being cancelled by the next
    estimate."""
    run = "drift2"
    sets = {"map": "4x4"}
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", sets=sets, drift=["p=-0.005"],
                        drift_persist=True, lockstep_timeout_s=1.0)
    det = DetectorNode("frozenlake", run, topo.session(), mode="drift", sets=sets, drift_episodes="continue")
    agent = AgentDaemon("frozenlake", run, topo.session(), budget_ms=3, sweep=SMALL_SWEEP,
                        resweep=ResweepRule(move=0.1), sets=sets, alpha="auto")
    watcher = topo.session()
    alphas: list[AlphaSelected] = []
    estimates: list[ParamEstimate] = []
    watcher.declare_subscriber(keys.alpha(run), lambda s: alphas.append(decode(AlphaSelected, s.payload.to_bytes())))
    watcher.declare_subscriber(keys.estimate(run),
                               lambda s: estimates.append(decode(ParamEstimate, s.payload.to_bytes())))
    for n in (sim, det, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 80 and bool(alphas), 20), "no α was selected"
    started = agent.worker.submitted  # the sweep jobs handed to the worker
    assert 1 <= started and len(estimates) > 4 * started  # an estimate (nearly) every step, few sweeps
    assert min(e.params["slip"][0] for e in estimates) < 0.85  # the estimate followed p down (to ~0.6)
    assert alphas[0].alpha in (0.0, 0.5, 1.0)


def test_drift_rules_parse_and_refuse_with_the_field() -> None:
    spec = get("cartpole")
    rules = parse_drift(spec, ["masspole=0.1", "gravity=walk:1@3"])
    sched = DriftSchedule(spec, rules, seed=1)
    sched.start_episode(spec.default_params(), 0)
    first = sched.step(0)
    assert float(first["masspole"]) == pytest.approx(0.2) and "gravity" in first
    assert "gravity" not in sched.step(1) and "gravity" in sched.step(3)
    again = DriftSchedule(spec, rules, seed=1)
    again.start_episode(spec.default_params(), 0)
    assert again.step(0) == first  # seeded
    lake = get("frozenlake")
    low = DriftSchedule(lake, parse_drift(lake, ["p=-0.6"]))
    low.start_episode(lake.default_params(), 0)
    low.step(0)
    assert low.step(1) == {"p": "0.0"}  # kept in the range, as NS-Gym keeps p >= 0
    for bad, field in (("map=1", "drift.map"), ("x=1", "drift.x"), ("p", "drift"), ("p=walk:-1", "drift.p"),
                       ("p=0.1@0", "drift.p"), ("p=abc", "drift.p")):
        with pytest.raises(ParamError) as info:
            parse_drift(lake, [bad])
        assert info.value.field == field


def test_resweep_rule() -> None:
    rule = ResweepRule(move=0.1, seconds=1.0)
    a, b = {"map": ["SF", "FG"], "slip": [1.0, 0.0, 0.0]}, {"map": ["SF", "FG"], "slip": [0.95, 0.025, 0.025]}
    assert distance(b, a) == pytest.approx(0.05)
    assert distance({"gravity": 20.0}, {"gravity": 10.0}) == pytest.approx(1.0)
    assert distance({"map": ["SF", "HG"], "slip": [1.0, 0, 0]}, a) == math.inf
    assert rule.due(b, None, 0.0) == (True, False)
    assert rule.due(b, a, 5.0) == (False, False)  # not far enough
    far = {"map": ["SF", "FG"], "slip": [0.8, 0.1, 0.1]}
    assert rule.due(far, a, 0.5) == (False, True)  # far, but too soon: waits
    assert rule.due(far, a, 1.5) == (True, False)
    steps = ResweepRule(move=0.1, steps=10)  # the NS-Gym agent's: decisions, not seconds
    assert steps.due(far, a, 99.0, 9) == (False, True) and steps.due(far, a, 0.0, 10) == (True, False)
    for field, kw in (("resweep_s", {"seconds": -1.0}), ("resweep_move", {"move": math.nan}),
                      ("resweep_steps", {"steps": -1})):
        with pytest.raises(ParamError) as info:
            ResweepRule(**kw)
        assert info.value.field == field


def test_bad_drift_options_exit_2_naming_the_field() -> None:
    out = cli_run("simulator", "--env", "frozenlake", "--run", "bad", "--drift", "map=1")
    assert out.returncode == 2 and "drift.map" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize(("env", "sets", "moved", "obs"), [
    ("gymcliff", {"p": "1"}, {"slip": [0.9, 0.04, 0.03, 0.03]}, [36.0]),
    ("gymcliff", {"p": "0.9"}, {"slip": [1.0, 0.0, 0.0, 0.0]}, [36.0]),  # outcomes become impossible
    ("bridge", {"p": "1"}, {"slip": [0.8, 0.1, 0.1]}, [20.0]),
    ("cartpole", {}, {"gravity": 9.8, "masscart": 1.0, "masspole": 0.3, "length": 0.5, "force_mag": 10.0,
                      "tau": 0.02}, [0.01, 0.0, 0.02, 0.0]),
])
@pytest.mark.slow
def test_a_drifted_estimate_rebinds_the_search_and_decides_as_a_fresh_one(topo, env, sets, moved, obs) -> None:
    """An estimate of the same problem re-binds the agent's compiled search (no new search per step of a
    drift) and the next decision equals that of an agent started on those params."""
    topo.session(listen=True)
    drifting = AgentDaemon(env, "rb1" + env, topo.session(), sweep=None, alpha=0.0, sets=sets)
    topo.nodes.append(drifting)
    search = drifting.planner.search
    params = {**get(env).make_params(sets).to_dict(), **moved}
    drifting._apply_estimate(ParamEstimate(run="rb1" + env, env=env, params=params, source="drift-estimate", seq=5,
                                           wall_time=0.0))
    assert drifting.planner.search is search and drifting.planner.search.model.params.to_dict() == params
    fresh = AgentDaemon(env, "rb2" + env, topo.session(), sweep=None, alpha=0.0,
                        sets={k: ",".join(map(str, v)) if isinstance(v, list) else str(v) for k, v in moved.items()}
                        if env in ("gymcliff", "bridge") else {k: str(v) for k, v in moved.items()})
    topo.nodes.append(fresh)
    s = State(run="x", episode=0, step=0, env=env, observation=obs, reward=0.0, terminated=False, truncated=False,
              wall_time=0.0)
    drifting.budget = fresh.budget = replace(drifting.budget, ms=None, iterations=200)
    a, b = drifting.decide(s), fresh.decide(s)
    assert (a.action, a.g_values, a.iterations) == (b.action, b.g_values, b.iterations)


def test_an_estimate_of_another_map_builds_a_new_search(topo) -> None:
    """A map of the same size is another problem: its tables are not the drift of the old ones."""
    topo.session(listen=True)
    node = AgentDaemon("frozenlake", "rb3", topo.session(), sweep=None, alpha=0.0, sets={"map": "4x4"})
    topo.nodes.append(node)
    search = node.planner.search
    other = get("frozenlake").make_params({"map": "SFFF/FFFH/FHFH/HFFG", "p": "0.9"}).to_dict()
    node._apply_estimate(ParamEstimate(run="rb3", env="frozenlake", params=other, source="noise-model", seq=7,
                                       wall_time=0.0))
    assert node.planner.search is not search and node.planner.search.model.params.to_dict() == other


def test_an_exact_rebind_leaves_the_bound_of_a_fresh_search() -> None:
    """From a slipping cliff to a deterministic one: outcomes become impossible. An exact rebind bounds the
    leaves over the outcomes a fresh search allows for, with the fresh search's bound; a plain one keeps
    allowing for the slipping model's outcomes."""
    import numpy as np

    from agent.planner import build_search, choose_search

    spec = get("gymcliff")
    slipping, still = spec.make_params({"p": "0.7"}), spec.make_params({"p": "1"})
    bound = choose_search(spec, leaf="bound")
    fresh = build_search(spec, still, bound)
    for exact in (True, False):
        search = build_search(spec, slipping, bound)
        search.rebind(spec.make_model(still), exact=exact)
        assert np.array_equal(search._bound_support, fresh._bound_support) is exact
        if exact:
            assert np.array_equal(search.bound, fresh.bound)
    # the preset's discounted leaf is the new model's own at every rebind
    search = build_search(spec, slipping, choose_search(spec))
    search.rebind(spec.make_model(still))
    assert np.array_equal(search.bound, build_search(spec, still, choose_search(spec)).bound)
