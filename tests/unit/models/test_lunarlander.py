"""LunarLander: params validation, world/model equivalence in flight, purity, post-touchdown replays.

Run as a script for the numbers quoted in docs/lunarlander.md:
``.venv/bin/python -m tests.test_lunarlander`` (cost per model step, post-touchdown replay error).
"""

from __future__ import annotations

import math
import pickle
import time

import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic

from agent.models.base import ParamError
from agent.models.lunarlander import (
    MAX_STEPS,
    LunarLanderModel,
    LunarLanderParams,
    LunarLanderState,
    observation,
)
from agent.worlds.lunarlander import LunarLanderWorld

# ---------------------------------------------------------------------------------------------
# Params


def test_params_defaults_and_to_dict() -> None:
    p = LunarLanderParams()
    assert p.to_dict() == {"wind_power": 0.0, "turbulence_power": 0.0, "gravity": -10.0}
    q = LunarLanderParams(wind_power="15", turbulence_power=1, gravity=-11.5)
    assert q.to_dict() == {"wind_power": 15.0, "turbulence_power": 1.0, "gravity": -11.5}
    assert isinstance(q.wind_power, float) and isinstance(q.turbulence_power, float)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("wind_power", math.nan),
        ("wind_power", math.inf),
        ("wind_power", -0.5),
        ("wind_power", 50.5),
        ("wind_power", "strong"),
        ("wind_power", None),
        ("turbulence_power", -math.inf),
        ("turbulence_power", 5.01),
        ("turbulence_power", [1.0]),
        ("gravity", math.nan),
        ("gravity", 0.0),
        ("gravity", 1.0),
        ("gravity", -12.0),
        ("gravity", -100.0),
        ("gravity", "down"),
    ],
)
def test_params_rejects(field: str, value: object) -> None:
    with pytest.raises(ParamError) as info:
        LunarLanderParams(**{field: value})
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}:")


def test_params_accepts_range_ends() -> None:
    LunarLanderParams(wind_power=0.0, turbulence_power=0.0, gravity=-11.999)
    LunarLanderParams(wind_power=50.0, turbulence_power=5.0, gravity=-1e-3)


def test_registry_builds_lunarlander() -> None:
    from agent.envs import make_model, make_params, make_world

    params = make_params("lunarlander", {"wind_power": "10", "gravity": "-9"})
    assert params == LunarLanderParams(wind_power=10.0, gravity=-9.0)
    model = make_model("lunarlander", params)
    world = make_world("lunarlander", params)
    assert isinstance(model, LunarLanderModel) and isinstance(world, LunarLanderWorld)
    assert (model.name, model.n_actions, model.max_steps) == ("lunarlander", 4, MAX_STEPS) == (world.env_name, 4, 1000)


# ---------------------------------------------------------------------------------------------
# Helpers


def first_touch(world: LunarLanderWorld, obs: np.ndarray) -> bool:
    return bool(obs[6] or obs[7])


def replay_in_flight(
    params: LunarLanderParams, seeds: range, model_params: LunarLanderParams | None = None, noise_offset: int = 0
) -> tuple[float, int]:
    """Max |obs_world - obs_model| (and reward) over random in-flight replays; number of steps compared.

    The world runs a random prefix, then world and model replay the same random actions from the
    world's snapshot, both drawing the engine dispersion from equally seeded streams.
    """
    world = LunarLanderWorld(params)
    model = LunarLanderModel(model_params or params)
    worst, compared = 0.0, 0
    for seed in seeds:
        obs, term = world.reset(seed), False
        rng = np.random.default_rng(seed)
        for _ in range(int(rng.integers(0, 30))):
            obs, _, term, _ = world.step(int(rng.integers(4)))
        if term or first_touch(world, obs):
            continue
        state = world.model_state()
        world.set_noise_rng(np.random.default_rng(10_000 + seed))
        model_rng = np.random.default_rng(10_000 + seed + noise_offset)
        for _ in range(200):
            a = int(rng.integers(4))
            obs, r, term, _ = world.step(a)
            if first_touch(world, obs):
                break
            state, mr, mterm = model.step(state, a, model_rng)
            worst = max(
                worst,
                float(np.max(np.abs(model.state_vector(state).astype(np.float64) - obs))),
                abs(mr - r),
                float(mterm != term),
            )
            compared += 1
            if term:
                break
    return worst, compared


# ---------------------------------------------------------------------------------------------
# Initial states and equivalence in flight


def test_initial_state_is_gymnasium_reset() -> None:
    world, model = LunarLanderWorld(), LunarLanderModel()
    for seed in (0, 1, 12345):
        obs = world.reset(seed)
        state = model.initial_from_seed(seed)
        assert state == world.model_state()
        assert np.array_equal(observation(state), obs)
        assert state.t == 0 and len(state.terrain) == 11 and state.awake == (True, True, True)
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    s1 = model.initial(rng_a)
    assert s1 == model.initial_from_seed(int(rng_b.integers(0, 2**31 - 1)))
    assert model.initial(np.random.default_rng(4)).terrain != s1.terrain


@pytest.mark.parametrize(
    "params",
    [
        LunarLanderParams(),
        LunarLanderParams(wind_power=10.0),
        LunarLanderParams(wind_power=20.0),
        LunarLanderParams(wind_power=15.0, turbulence_power=1.5, gravity=-7.5),
    ],
    ids=["wind0", "wind10", "wind20", "wind15-turb1.5-g7.5"],
)
def test_model_replays_world_in_flight(params: LunarLanderParams) -> None:
    worst, compared = replay_in_flight(params, range(6))
    assert compared >= 150  # the comparison is not vacuous
    assert worst <= 1e-6, worst


def test_equivalence_test_can_fail() -> None:
    """Wrong physics or wrong noise in the model shows up as a large replay error."""
    wrong_params, _ = replay_in_flight(LunarLanderParams(wind_power=20.0), range(3), LunarLanderParams())
    assert wrong_params > 1e-3
    wrong_gravity, _ = replay_in_flight(LunarLanderParams(), range(3), LunarLanderParams(gravity=-9.0))
    assert wrong_gravity > 1e-3
    wrong_noise, _ = replay_in_flight(LunarLanderParams(), range(3), noise_offset=1)
    assert wrong_noise > 1e-3


def test_set_params_between_steps_is_replayed() -> None:
    """The world applies new wind and gravity at the next step; a model with those params follows."""
    world = LunarLanderWorld(LunarLanderParams())
    world.reset(7)
    for _ in range(5):
        world.step(0)
    new = LunarLanderParams(wind_power=18.0, turbulence_power=0.5, gravity=-6.0)
    world.set_params(new)
    assert world.params == new and tuple(world.unwrapped.world.gravity) == (0.0, -6.0)
    state = world.model_state()
    world.set_noise_rng(np.random.default_rng(1))
    model, rng = LunarLanderModel(new), np.random.default_rng(1)
    for a in [2, 2, 1, 0, 3, 2, 0, 0, 1, 2] * 3:
        obs, r, _, _ = world.step(a)
        state, mr, _ = model.step(state, a, rng)
        assert np.array_equal(model.state_vector(state), obs) and mr == r
    assert world.t == 35 and state.t == 35


def test_model_follows_any_terrain() -> None:
    """One model plans for episodes with different terrains (the snapshot carries it)."""
    world, model = LunarLanderWorld(), LunarLanderModel()
    model.initial_from_seed(99)
    for seed in (3, 4, 3):
        world.reset(seed)
        state = world.model_state()
        world.set_noise_rng(np.random.default_rng(seed))
        rng = np.random.default_rng(seed)
        for a in (2, 0, 1, 3, 2):
            obs, r, _, _ = world.step(a)
            state, mr, _ = model.step(state, a, rng)
            assert np.array_equal(model.state_vector(state), obs) and mr == r


# ---------------------------------------------------------------------------------------------
# Purity and the model protocol


def landing_states(seed: int, params: LunarLanderParams | None = None) -> list[tuple[LunarLanderState, int]]:
    """(world snapshot, heuristic action) along one heuristic landing."""
    world = LunarLanderWorld(params)
    obs = world.reset(seed)
    out, done = [], False
    while not done:
        a = int(heuristic(world.unwrapped, obs))
        out.append((world.model_state(), a))
        obs, _, term, trunc = world.step(a)
        done = term or trunc
    return out


def test_step_is_pure() -> None:
    states = landing_states(1)
    model = LunarLanderModel()
    picks = [states[i] for i in range(0, len(states), 9)]  # in flight, at touchdown, resting
    assert any(s.contacts for s, _ in picks) and any(not s.contacts for s, _ in picks)
    other = np.random.default_rng(0)
    for state, a in picks:
        before = pickle.dumps(state)
        ref = model.step(state, a, np.random.default_rng(5))
        for _ in range(2):
            s, b = states[int(other.integers(len(states)))]  # disturb the planning world in between
            model.step(s, b, np.random.default_rng(6))
            assert model.step(state, a, np.random.default_rng(5)) == ref
        assert pickle.dumps(state) == before


def test_noise_comes_from_rng() -> None:
    model = LunarLanderModel()
    state = model.initial_from_seed(2)
    fired = {model.step(state, 2, np.random.default_rng(k))[0] for k in range(3)}
    assert len(fired) == 3  # the main engine's dispersion is drawn from rng
    idle = {model.step(state, 0, np.random.default_rng(k))[0] for k in range(3)}
    assert len(idle) == 1  # drawn but unused without an engine
    rng, ref = np.random.default_rng(8), np.random.default_rng(8)
    model.step(state, 1, rng)
    ref.random(2)
    assert rng.bit_generator.state == ref.bit_generator.state  # two draws per step, as gymnasium


def test_protocol_pieces() -> None:
    model = LunarLanderModel()
    state = model.initial_from_seed(0)
    nxt, r, term = model.step(state, 3, np.random.default_rng(0))
    assert isinstance(r, float) and isinstance(term, bool) and nxt.t == 1
    assert hash(model.key(nxt)) == hash(model.key(nxt)) and model.key(nxt) != model.key(state)
    v = model.state_vector(nxt)
    assert v.shape == (8,) and v.dtype == np.float32
    with pytest.raises(ValueError):
        model.step(state, 4, np.random.default_rng(0))
    clone = pickle.loads(pickle.dumps(model))
    assert clone.params == model.params
    assert clone.step(state, 2, np.random.default_rng(1)) == model.step(state, 2, np.random.default_rng(1))


def test_world_interface() -> None:
    world = LunarLanderWorld(LunarLanderParams(wind_power=10.0))
    assert world.env_name == "lunarlander" and world.env.spec.max_episode_steps == MAX_STEPS
    obs = world.reset(5)
    assert obs.shape == (8,) and world.t == 0
    obs, r, term, trunc = world.step(2)
    assert world.t == 1 and isinstance(r, float) and not term and not trunc
    assert world.model_state().t == 1
    world.env.reset(seed=1)  # behind the world's back: its snapshot pointers are stale
    with pytest.raises(RuntimeError):
        world.model_state()
    with pytest.raises(RuntimeError):
        LunarLanderWorld().step(0)


# ---------------------------------------------------------------------------------------------
# After touchdown: measured, not asserted tightly


def touchdown_replay_error(
    seeds: range, horizon: int, params: LunarLanderParams | None = None, before: int = 10
) -> dict[str, float]:
    """Replay heuristic landings from world snapshots (from ``before`` steps ahead of the first
    touchdown to the end of the episode) for ``horizon`` steps each, with the world's noise.

    Returns the number of replays, the fraction that stay bit-identical, the max and 99th
    percentile over replays of the largest error in the six continuous observation entries, the
    fraction of replays in which a leg-contact flag or the termination differs at some step, and
    how many world episodes landed (+100).
    """
    params = params or LunarLanderParams()
    world, model = LunarLanderWorld(params), LunarLanderModel(params)
    cont, exact, flags, terms, landed = [], [], [], [], 0
    for seed in seeds:
        obs = world.reset(seed)
        world.set_noise_rng(np.random.default_rng(seed + 100))
        noise = np.random.default_rng(seed + 100)
        rec, done = [], False
        while not done:
            a = int(heuristic(world.unwrapped, obs))
            s, ns = world.model_state(), noise.bit_generator.state
            obs, r, term, trunc = world.step(a)
            noise.random(2)
            rec.append((s, a, ns, obs, r, term))
            done = term or trunc
        td = next((i for i, x in enumerate(rec) if x[3][6] or x[3][7]), None)
        if td is None:
            continue
        landed += rec[-1][4] == 100.0
        for start in range(max(0, td - before), len(rec)):
            state = rec[start][0]
            rng = np.random.default_rng()
            rng.bit_generator.state = rec[start][2]
            err, same, flag, tmis = 0.0, True, False, False
            for k in range(start, min(start + horizon, len(rec))):
                state, r, term = model.step(state, rec[k][1], rng)
                v = model.state_vector(state).astype(np.float64)
                err = max(err, float(np.max(np.abs(v[:6] - rec[k][3][:6]))))
                same = same and np.array_equal(v, rec[k][3]) and r == rec[k][4] and term == rec[k][5]
                flag = flag or not np.array_equal(v[6:], rec[k][3][6:])
                tmis = tmis or term != rec[k][5]
                if term or rec[k][5]:
                    break
            cont.append(err)
            exact.append(same)
            flags.append(flag)
            terms.append(tmis)
    e = np.array(cont)
    return {
        "replays": len(e),
        "exact": float(np.mean(exact)),
        "max_err": float(e.max()),
        "p99_err": float(np.quantile(e, 0.99)),
        "flag_mismatch": float(np.mean(flags)),
        "term_mismatch": float(np.mean(terms)),
        "landed": landed,
    }


def single_steps_near_ground(seeds: range, params: LunarLanderParams | None = None) -> tuple[int, int]:
    """(steps with any Box2D contact, of which the model's one-step prediction from the world's
    snapshot gives the world's observation, reward and termination bit for bit)."""
    params = params or LunarLanderParams()
    world, model = LunarLanderWorld(params), LunarLanderModel(params)
    near = same = 0
    for seed in seeds:
        obs = world.reset(seed)
        world.set_noise_rng(np.random.default_rng(seed + 100))
        noise = np.random.default_rng(seed + 100)
        done = False
        while not done:
            a = int(heuristic(world.unwrapped, obs))
            s, ns = world.model_state(), noise.bit_generator.state
            obs, r, term, trunc = world.step(a)
            noise.random(2)
            done = term or trunc
            if not (s.contact_order or world.model_state().contact_order):
                continue
            rng = np.random.default_rng()
            rng.bit_generator.state = ns
            s2, r2, t2 = model.step(s, a, rng)
            near += 1
            same += bool(np.array_equal(model.state_vector(s2), obs) and r2 == r and t2 == term)
    return near, same


def test_replays_after_touchdown_run() -> None:
    m = touchdown_replay_error(range(2), horizon=20)
    assert m["replays"] > 50 and math.isfinite(m["max_err"]) and math.isfinite(m["p99_err"])
    assert m["landed"] >= 1  # the world (warm starting on) can land; with it off every landing crashes


# ---------------------------------------------------------------------------------------------
# Measurements for docs/lunarlander.md


def _cost_per_step(model: LunarLanderModel, states: list[LunarLanderState], n: int = 20_000) -> float:
    rng = np.random.default_rng(0)
    model.step(states[0], 0, rng)
    t0 = time.perf_counter()
    for i in range(n):
        model.step(states[i % len(states)], i % 4, rng)
    return (time.perf_counter() - t0) / n * 1e6


def _gym_step_cost(n: int = 20_000) -> float:
    """gymnasium's own ``LunarLander.step`` in flight (reset every 40 steps), for comparison."""
    from gymnasium.envs.box2d.lunar_lander import LunarLander

    env = LunarLander(enable_wind=True)
    t = 0.0
    for i in range(n):
        if i % 40 == 0:
            env.reset(seed=i)
        t0 = time.perf_counter()
        env.step(i % 4)
        t += time.perf_counter() - t0
    return t / n * 1e6


def _heuristic_landings(warm_starting: bool, seeds: range = range(20)) -> int:
    """Heuristic episodes of stock gymnasium (no wind, no turbulence) that end in a landing (+100)."""
    import gymnasium as gym

    env = gym.make("LunarLander-v3", enable_wind=True, wind_power=0.0, turbulence_power=0.0)
    landed = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        env.unwrapped.world.warmStarting = warm_starting
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(int(heuristic(env.unwrapped, obs)))
            done = term or trunc
        landed += r == 100
    return landed


def _canonicalize_rate(seeds: range = range(20)) -> float:
    """Fraction of world steps in which canonicalize moves the lander's centre of mass."""
    world = LunarLanderWorld(LunarLanderParams(wind_power=10.0), replayable=False)
    moved = total = 0
    for seed in seeds:
        obs = world.reset(seed)
        done = False
        while not done:
            obs, _, term, trunc = world.step(int(heuristic(world.unwrapped, obs)))
            lander = world.unwrapped.lander
            c = tuple(lander.worldCenter)
            lander.transform = (lander.position, lander.angle)
            moved += tuple(lander.worldCenter) != c
            total += 1
            done = term or trunc
    return moved / total


def main() -> None:
    on, off = _heuristic_landings(True), _heuristic_landings(False)
    print(f"heuristic landings out of 20, warm starting on: {on}, off: {off}")
    print(f"steps where canonicalize moves the centre of mass: {_canonicalize_rate():.2%}")
    model = LunarLanderModel()
    path = [s for s, _ in landing_states(1)]
    flight = [s for s in path[:100] if not s.contacts]
    ground = [s for s in path if s.contacts]
    print(f"gymnasium env.step (no snapshot), in flight: {_gym_step_cost():.1f} us")
    print(f"model.step in flight:     {_cost_per_step(model, flight):.1f} us")
    print(f"model.step on the ground: {_cost_per_step(model, ground):.1f} us")
    world = LunarLanderWorld()
    world.reset(1)
    t0 = time.perf_counter()
    for _ in range(2000):
        world.model_state()
    print(f"world.model_state():      {(time.perf_counter() - t0) / 2000 * 1e6:.1f} us (in flight)")
    for wind in (0.0, 10.0, 20.0):
        worst, n = replay_in_flight(LunarLanderParams(wind_power=wind), range(30))
        print(f"in-flight replays, wind {wind:4}: max error {worst:.3g} over {n} steps")
    for wind in (0.0, 10.0, 20.0):
        near, same = single_steps_near_ground(range(20), LunarLanderParams(wind_power=wind))
        print(f"single steps near the ground, wind {wind:4}: {same}/{near} bit-identical ({same / near:.2%})")
    for wind in (0.0, 10.0, 20.0):
        m = touchdown_replay_error(range(20), horizon=30, params=LunarLanderParams(wind_power=wind))
        print(f"post-touchdown, wind {wind:4}: " + ", ".join(f"{k} {v:.3g}" for k, v in m.items()))


if __name__ == "__main__":
    main()
