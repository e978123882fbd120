"""LunarLander in the daemon: the world's snapshot on the wire, checked, planned from, and a wind change."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from agent.envs import get as get_env
from agent.models.lunarlander import CHUNKS, LunarLanderState
from agent.models.lunarlander_snapshot import FIXED, MAX_LENGTH, decode, encode
from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import node_status as status
from agent.nodes.harness import wait_for
from agent.pamcts import Planner
from agent.policies.stale import stale_q
from agent.search.types import Budget
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import MAX_SNAPSHOT, AlphaSelected, ChangeCommand, State
from schemas.wire import MAX_PAYLOAD, WireError
from schemas.wire import decode as wire_decode
from schemas.wire import encode as wire_encode
from simulator_node.node import SimulatorNode

SPEC = get_env("lunarlander")


def _state_msg(world, snapshot, step: int, run: str = "r") -> State:
    return State(run=run, episode=0, step=step, env="lunarlander",
                 observation=SPEC.encode_observation(None, world), snapshot=snapshot, reward=0.0,
                 terminated=False, truncated=False, wall_time=1.0)


@functools.cache
def _landing_states(wind: str = "10", seed: int = 4) -> tuple[object, list[LunarLanderState]]:
    """World snapshots of one episode flown by gymnasium's heuristic pilot: in flight and on the ground."""
    from gymnasium.envs.box2d.lunar_lander import heuristic

    params = SPEC.make_params({"wind_power": wind})
    world = SPEC.make_world(params)
    obs = world.reset(seed)
    states = []
    for _ in range(400):
        states.append(world.model_state())
        obs, _, term, trunc = world.step(int(heuristic(world.unwrapped, obs)))
        if term or trunc:
            break
    return params, states


def test_snapshot_round_trip_through_the_wire_plans_identically() -> None:
    params, states = _landing_states()
    touching = [s for s in states if s.contacts]
    assert touching and len(touching[-1].contact_order) >= 2, "the episode never touched down"
    picks = [states[0], states[len(states) // 2], touching[0], touching[-1]]
    q = stale_q("lunarlander", params=params)
    own = Planner(SPEC.make_search(params), q, 0.5)  # the world's own state, planned on one model
    agent = Planner(SPEC.make_search(params), q, 0.5)  # the decoded one, on the agent's separate model
    for s in picks:
        world = type("W", (), {"model_state": lambda self, s=s: s, "obs": np.zeros(8)})()
        payload = wire_encode(_state_msg(world, SPEC.snapshot(agent.model, world), s.t))
        assert len(payload) < MAX_PAYLOAD
        msg = wire_decode(State, payload)
        got = SPEC.decode(agent.model, msg.observation, msg.step, msg.snapshot)
        assert got == s and agent.model.key(got) == own.model.key(s)
        a = own.decide(s, s.t, Budget(iterations=12), seed=5)
        b = agent.decide(got, s.t, Budget(iterations=12), seed=5)
        assert a.action == b.action and a.iterations == b.iterations == 12
        np.testing.assert_array_equal(a.visits, b.visits)
        np.testing.assert_array_equal(a.g, b.g)
        np.testing.assert_array_equal(a.q, b.q)


def _largest() -> LunarLanderState:
    _, states = _landing_states()
    s = states[-1]
    pairs = [(b, e) for b in range(3) for e in range(CHUNKS)]
    contacts = tuple((b, e, ((2**32 - 1, 1e6, -1e6), (0, 1.5, -2.5))) for b, e in pairs)
    return s._replace(contacts=contacts, contact_order=tuple(pairs), prev_shaping=-1e6)


def test_snapshot_sizes_stay_far_below_the_message_limit() -> None:
    _, states = _landing_states()
    assert len(encode(states[0])) == FIXED + 2  # in flight: no contacts
    big = _largest()
    flat = encode(big)
    assert len(flat) == MAX_LENGTH <= MAX_SNAPSHOT and decode(flat, big.t) == big
    world = type("W", (), {"obs": np.zeros(8)})()
    payload = wire_encode(_state_msg(world, flat, big.t))
    assert len(payload) < MAX_PAYLOAD / 10, len(payload)
    with pytest.raises(WireError, match="snapshot") as e:  # more numbers than a State may hold
        wire_decode(State, _raw_state(flat * 3))
    assert e.value.reason == "validation"


def _raw_state(snapshot: list[float]) -> bytes:
    import msgpack

    good = State(run="r", episode=0, step=0, env="lunarlander", observation=[0.0] * 8, reward=0.0,
                 terminated=False, truncated=False, wall_time=1.0).model_dump(mode="json")
    return msgpack.packb({**good, "snapshot": snapshot})


def _bad(flat: list[float], i: int, v: float) -> list[float]:
    out = list(flat)
    out[i] = v
    return out


def _malformed(flat: list[float]) -> dict[str, list[float]]:
    n_c = FIXED  # index of n_contacts
    return {
        "format": _bad(flat, 0, 2.0),
        "bodies[0][0]": _bad(flat, 1, 1e9),
        "bodies[1][3]": _bad(flat, 1 + 6 + 3, math.inf),
        "joints[0].limit_state": _bad(flat, 1 + 18 + 4, 7.0),
        "awake[0]": _bad(flat, 1 + 18 + 10, 0.5),
        "terrain[0]": _bad(flat, FIXED - CHUNKS, -1.0),
        "wind_idx": _bad(flat, FIXED - CHUNKS - 2, 0.25),
        "n_contacts": _bad(flat, n_c, 99.0),
        "contacts[0].body": _bad(flat, n_c + 1, 3.0),
        "contacts[0].edge": _bad(flat, n_c + 2, float(CHUNKS)),
        "contacts[0].n_points": _bad(flat, n_c + 3, 0.0),
        "contacts[0].points[0].normal_impulse": _bad(flat, n_c + 5, -1.0),
        "ends before": flat[:-1],
        "left after": flat + [0.0],
        "at most": flat + [0.0] * MAX_LENGTH,
    }


def test_malformed_snapshots_are_refused_naming_the_entry() -> None:
    _, states = _landing_states()
    s = next(s for s in states if s.contacts)
    flat = encode(s)
    assert decode(flat, s.t) == s
    for name, bad in _malformed(flat).items():
        with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
            decode(bad, s.t)
    dup = encode(s._replace(contact_order=s.contact_order[:1] * 2))
    with pytest.raises(ValueError, match="contact_order: a .* pair is listed twice"):
        decode(dup, s.t)
    with pytest.raises(ValueError, match="step"):
        decode(flat, 1001)
    with pytest.raises(ValueError, match="snapshot: lunarlander is planned from the world's snapshot"):
        SPEC.decode(None, [0.0] * 8, 3, None)


@pytest.mark.slow
def test_snapshots_at_the_edges_of_their_ranges_step_without_crashing_box2d() -> None:
    """Box2D aborts the process on a failed assertion (a negative normal impulse of a two-point manifold
    did): every snapshot the decoder accepts must step. Each entry at each edge value alone, then mixes."""
    _, states = _landing_states()
    two_points = [s for s in states if any(len(p) == 2 for _, _, p in s.contacts)]
    assert two_points, "no two-point manifold in the episode"
    model = SPEC.make_model()
    edges = (0.0, 1.0, 2.0, 3.0, -1e4, 1e4, -1e3, 1e3, 1e5, -1e6, 1e6, 3600.0, 13.33, -1e9, 1e9, 2.0**32 - 1)
    rng = np.random.default_rng(0)

    def step(flat: list[float], t: int) -> None:
        x = decode(flat, t)
        for a in (2, 1, 3, 0):
            x, _, term = model.step(x, a, np.random.default_rng(a))
            if term:
                return

    for s in (states[0], two_points[len(two_points) // 2], two_points[-1]):
        base = encode(s)
        accepted = {i: [v for v in edges if _decodes(_bad(base, i, v), s.t)] for i in range(1, len(base))}
        for i, values in accepted.items():
            for v in values:
                step(_bad(base, i, v), s.t)
        for _ in range(20):
            flat = list(base)
            for i in rng.choice(np.arange(1, len(base)), size=4, replace=False):
                if accepted[i]:
                    flat[i] = float(rng.choice(accepted[i]))
            step(flat, s.t)


def _decodes(flat: list[float], t: int) -> bool:
    try:
        decode(flat, t)
    except ValueError:
        return False
    return True


def test_a_malformed_snapshot_is_rejected_counted_and_the_agent_keeps_deciding(topo) -> None:
    import msgpack
    import zenoh

    run = "llbad"
    sim = SimulatorNode("lunarlander", run, topo.session(listen=True), mode="lockstep")
    agent = AgentDaemon("lunarlander", run, topo.session(), budget_ms=5, sweep=None)
    attacker = topo.session()
    for n in (sim, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 3), "decisions do not flow"
    flat = encode(next(s for s in _landing_states()[1] if s.contacts))  # one with contacts, to break them
    good = _state_msg(sim.world, flat, 1, run).model_dump(mode="json")
    # each valid as a message (finite numbers, not too many) and refused by the environment's decoder
    bad = [{**good, "snapshot": s} for s in _malformed(flat).values()
           if len(s) <= MAX_SNAPSHOT and all(map(math.isfinite, s))]
    bad.append({**good, "snapshot": None})
    for p in bad:
        attacker.put(keys.state(run), msgpack.packb(p), congestion_control=zenoh.CongestionControl.BLOCK)
    for s in (flat + [0.0] * MAX_SNAPSHOT, _malformed(flat)["bodies[1][3]"]):  # too many numbers, an infinity:
        attacker.put(keys.state(run), msgpack.packb({**good, "snapshot": s}),  # the schema refuses them
                     congestion_control=zenoh.CongestionControl.BLOCK)
    before = sim.applied
    assert wait_for(lambda: status(attacker, run, "agent").rejected.get("bad-state", 0) >= len(bad)), \
        status(attacker, run, "agent").rejected
    assert wait_for(lambda: status(attacker, run, "agent").rejected.get("validation", 0) >= 2)
    assert wait_for(lambda: sim.applied > before + 3), "the agent stopped deciding"


@pytest.mark.slow
def test_a_wind_change_in_lockstep_ends_with_an_alpha_selection_and_no_misses(topo) -> None:
    run = "llwind"
    sim = SimulatorNode("lunarlander", run, topo.session(listen=True), mode="lockstep", lockstep_timeout_s=5.0)
    det = DetectorNode("lunarlander", run, topo.session(), sigma=dict(SPEC.example_sigma))
    # a tiny sweep, as given: the paper preset sets none of the sweep's options (the best preset's takes seconds)
    sweep = {"grid": (0.0, 0.5, 0.9, 1.0), "iterations": 2, "episodes": 1, "horizon": 10, "time_budget_s": 20.0}
    agent = AgentDaemon("lunarlander", run, topo.session(), budget_ms=10, sweep=sweep, preset="paper")
    watcher = topo.session()
    alphas: list[AlphaSelected] = []
    watcher.declare_subscriber(keys.alpha(run),
                               lambda s: alphas.append(wire_decode(AlphaSelected, s.payload.to_bytes())))
    for n in (sim, det, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 10), "decisions do not flow"
    watcher.put(keys.change(run), wire_encode(ChangeCommand(run=run, env="lunarlander",
                                                            set=dict(SPEC.example_change), seq=1)))
    assert wait_for(lambda: agent.version > 0), "the agent never got the new estimate"
    true = float(SPEC.example_change["wind_power"])
    assert sim.params.wind_power == true and abs(agent.params.wind_power - true) < 5 * SPEC.example_sigma["wind_power"]
    assert wait_for(lambda: bool(alphas), 40), "no AlphaSelected"
    assert alphas[0].params_version == agent.version and alphas[0].alpha in sweep["grid"]
    assert wait_for(lambda: sim.applied >= 40)
    assert sim.misses == 0, sim.misses  # the simulator's verdict: every decision came before its timeout
    assert status(watcher, run, "agent").rejected.get("bad-state", 0) == 0
