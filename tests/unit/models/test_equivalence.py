"""The agent's models agree with the worlds (gymnasium envs) the simulator runs."""

from __future__ import annotations

import numpy as np
import pytest

from agent.envs import make_model, make_params, make_world
from agent.search import kernel as K

CARTPOLE_SETS = [{}, {"gravity": "20"}, {"gravity": "50"}, {"masspole": "1.2"}, {"gravity": "500", "length": "1"}]


@pytest.mark.parametrize("sets", CARTPOLE_SETS)
def test_cartpole_trajectories_bit_identical(sets: dict) -> None:
    params = make_params("cartpole", sets)
    model = make_model("cartpole", params)
    fp = params.as_array()
    rng = np.random.default_rng(7)
    for episode in range(5):
        world = make_world("cartpole", params)
        world.reset(episode)
        s = world.model_state()
        vec = np.asarray(s, dtype=np.float64)
        out = np.zeros(4)
        for _ in range(300):
            a = int(rng.integers(2))
            s, r, term = model.step(s, a, None)
            k_term = K.cartpole_step(fp, vec, a, out)
            vec = out.copy()
            _, wr, wterm, _ = world.step(a)
            ws = world.env.unwrapped.state
            assert tuple(ws) == tuple(s)  # bit-identical, not approximately equal
            assert tuple(vec) == tuple(s)
            assert (term, bool(k_term), r) == (wterm, wterm, wr)
            if term:
                break


def test_cartpole_world_params_change_between_steps() -> None:
    world = make_world("cartpole")
    world.reset(3)
    world.step(1)
    new = make_params("cartpole", {"masspole": "1.0"})
    world.set_params(new)
    s = world.model_state()
    expected, _, _ = make_model("cartpole", new).step(s, 0, None)
    world.step(0)
    assert tuple(world.env.unwrapped.state) == tuple(expected)
    assert world.env.unwrapped.total_mass == pytest.approx(2.0)


def _world_distribution(P: dict, s: int, a: int) -> dict[int, tuple[float, float, bool]]:
    out: dict[int, tuple[float, float, bool]] = {}
    for prob, n, r, d in P[s][a]:
        if prob == 0:
            continue
        p0 = out.get(n, (0.0, 0.0, False))[0]
        out[n] = (p0 + prob, float(r), bool(d))
    return out


@pytest.mark.parametrize("sets", [{"p": "1"}, {"p": "19/30"}, {"p": "1/3"}, {"slip": "0.7,0.2,0.1"},
                                  {"p": "0.8", "map": "SFFF/FHFH/FFFH/HFFG"}])
def test_frozenlake_tables_match_world(sets: dict) -> None:
    params = make_params("frozenlake", sets)
    tables = make_model("frozenlake", params).tables
    world = make_world("frozenlake", params)
    P = world.env.unwrapped.P
    for s in range(tables.n_cells):
        for a in range(4):
            want = _world_distribution(P, s, a)
            got = tables.distribution(s, a)
            assert set(want) == set(got), (s, a)
            for n in want:
                assert got[n][0] == pytest.approx(want[n][0], abs=1e-12)
                assert got[n][1:] == want[n][1:]


def test_frozenlake_world_samples_follow_slip() -> None:
    params = make_params("frozenlake", {"slip": "0.6,0.3,0.1"})
    world = make_world("frozenlake", params)
    counts = {}
    for i in range(3000):
        world.reset(i)
        world.env.unwrapped.s = 4  # centre: every direction is open
        n = world.step(1)[0]  # DOWN: intended 7, (a+1)%4 = RIGHT 5, (a-1)%4 = LEFT 3
        counts[n] = counts.get(n, 0) + 1
    assert abs(counts[7] / 3000 - 0.6) < 0.04
    assert abs(counts[5] / 3000 - 0.3) < 0.04
    assert abs(counts[3] / 3000 - 0.1) < 0.03


@pytest.mark.parametrize("p", ["0", "0.1", "0.2", "0.3"])
def test_cliff_tables_match_world(p: str) -> None:
    params = make_params("cliffwalking", {"p": p})
    tables = make_model("cliffwalking", params).tables
    env = make_world("cliffwalking", params).env.unwrapped
    for s in range(48):
        if s == 47 or 37 <= s <= 46:
            continue
        for a in range(4):
            got = {n: v[0] for n, v in tables.distribution(s, a).items()}
            want = env.outcomes(s, a)
            assert set(got) == set(want)
            for n in want:
                assert got[n] == pytest.approx(want[n], abs=1e-12)


def test_cliff_world_slips_at_rate_p() -> None:
    world = make_world("cliffwalking", make_params("cliffwalking", {"p": "0.3"}))
    slips = 0
    for i in range(2000):
        world.reset(i)
        world.step(0)  # UP from the start: slipping down keeps it in place
        slips += world.model_state().cell == 36
    assert abs(slips / 2000 - 0.3) < 0.04


def test_cliff_world_episode_matches_model_rewards() -> None:
    world = make_world("cliffwalking", make_params("cliffwalking", {"p": "0"}))
    world.reset(0)
    total = 0.0
    for a in [0] + [1] * 11 + [2]:
        _, r, term, _ = world.step(a)
        total += r
    assert term and total == pytest.approx(0.88)
