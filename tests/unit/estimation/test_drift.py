"""Drift estimators: parameters that move every step, tracked from the transitions of a drifting model."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from agent.envs import make_drift_estimator as drift_estimator
from agent.envs import make_model
from agent.estimation.drift import CartPoleDrift, TabularDrift
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams, CartPoleState, initial, step
from agent.models.cliffwalking import CliffParams
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import TabularState

LAKE4 = ("SFFF", "FHFH", "FFFH", "HFFG")


def lake_run(seed: int, p_of: Any, steps: int, **options: Any) -> tuple[np.ndarray, TabularDrift]:
    """Random actions on the 4x4 lake whose intended-move probability at step t is ``p_of(t)``;
    the estimate's error after each step."""
    est = drift_estimator("frozenlake", FrozenLakeParams.from_p(p_of(0), desc=LAKE4), **options)
    rng = np.random.default_rng(seed)
    state, errors = TabularState(0, 0), []
    for t in range(steps):
        model = make_model("frozenlake", FrozenLakeParams.from_p(p_of(t), desc=LAKE4))
        action = int(rng.integers(4))
        nxt, _, done = model.step(state, action, rng)
        est.observe(state, action, nxt)
        errors.append(est.params().p - p_of(t))
        state = TabularState(0, 0) if done else nxt
    return np.array(errors), est


def cartpole_run(seed: int, steps: int = 100, **options: Any) -> tuple[np.ndarray, np.ndarray, CartPoleDrift]:
    """The competition's CartPole drift (masspole +0.1 every step, gravity a random walk of s.d. 1 every
    3 steps) under random actions, observed in float32 as gymnasium returns it; errors per step."""
    rng = np.random.default_rng(seed)
    params = CartPoleParams()
    est = drift_estimator("cartpole", params, **options)
    state = initial(params, rng)
    gravity, masspole = params.gravity, params.masspole
    err_g, err_m = [], []
    for t in range(steps):
        masspole += 0.1
        if t % 3 == 0:
            gravity = max(0.01, gravity + rng.normal(0.0, 1.0))
        params = CartPoleParams(gravity=gravity, masspole=masspole)
        action = int(rng.integers(2))
        nxt, _, done = step(params, state, action)
        est.observe(np.float32(state).astype(float), action, np.float32(nxt).astype(float))
        got = est.params()
        err_g.append(got.gravity - gravity)
        err_m.append(got.masspole - masspole)
        state = initial(params, rng) if done else nxt
    return np.array(err_g), np.array(err_m), est


def test_lake_tracks_a_linear_drift() -> None:
    """p goes 1 -> 0.5 linearly over 200 steps: the estimate follows it and the trend has its sign and size."""
    errors, trends = [], []
    for seed in range(4):
        e, est = lake_run(seed, lambda t: 1.0 - 0.5 * t / 199, 200)
        errors.append(e[100:])
        trends.append(est.trend()["p"])
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    assert rmse < 0.15  # measured ~0.09; the start value kept (p = 1) is off by 0.375 on average
    assert abs(float(np.mean(errors))) < 0.06
    assert -0.004 < float(np.mean(trends)) < -0.0012  # true slope -0.0025 per step


def test_lake_ambiguous_outcomes_by_likelihood() -> None:
    """At the corner cell LEFT and UP stay put with intended or one slip move: a constant p = 0.6 is
    recovered only if a stay counts as p + q, not as an intended move."""
    params = FrozenLakeParams.from_p(0.6, desc=LAKE4)
    model = make_model("frozenlake", params)
    est = drift_estimator("frozenlake", FrozenLakeParams.from_p(1.0, desc=LAKE4), half_life=1e6, trend=False,
                          prior=1.0, window=5000)
    rng = np.random.default_rng(3)
    for _ in range(3000):
        action = int(rng.choice([0, 3]))  # LEFT, UP from cell 0: stays are ambiguous
        nxt, _, _ = model.step(TabularState(0, 0), action, rng)
        est.observe(TabularState(0, 0), action, nxt)
    assert abs(est.params().p - 0.6) < 0.05  # naive counting of stays as intended gives 0.8
    assert est.trend() == {"p": 0.0}
    assert 0.005 < est.sigma()["p"] < 0.025  # 1 / sqrt(3000 Fisher information 1.5625) = 0.0146


def test_lake_free_split() -> None:
    """A lopsided slip [0.5, 0.4, 0.1] is recovered with ``split="free"``; the equal split imposes 0.25 each."""
    true = FrozenLakeParams(desc=LAKE4, slip=(0.5, 0.4, 0.1))
    model = make_model("frozenlake", true)
    est = drift_estimator("frozenlake", FrozenLakeParams(desc=LAKE4), split="free", half_life=1e6, trend=False)
    equal = drift_estimator("frozenlake", FrozenLakeParams(desc=LAKE4), half_life=1e6, trend=False)
    rng = np.random.default_rng(5)
    state = TabularState(0, 0)
    for _ in range(3000):
        action = int(rng.integers(4))
        nxt, _, done = model.step(state, action, rng)
        est.observe(state, action, nxt)
        equal.observe(state, action, nxt)
        state = TabularState(0, 0) if done else nxt
    assert np.allclose(est.params().slip, true.slip, atol=0.05)
    assert equal.params().slip[1] == equal.params().slip[2]


def test_cliff_tracks_a_rising_slip() -> None:
    """The cliff's slip p goes 0 -> 0.3 over 300 steps (random actions from random cells)."""
    rng = np.random.default_rng(11)
    est = drift_estimator("cliffwalking", CliffParams())
    errors = []
    for t in range(300):
        p = 0.3 * t / 299
        model = make_model("cliffwalking", CliffParams(p=p))
        state = TabularState(int(rng.integers(0, 36)), 0)
        action = int(rng.integers(4))
        nxt, _, _ = model.step(state, action, rng)
        est.observe(state, action, nxt)
        errors.append(est.params().p - p)
    assert float(np.sqrt(np.mean(np.square(errors[100:])))) < 0.08
    assert 0.0004 < est.trend()["p"] < 0.002  # true 0.001 per step


def test_cartpole_tracks_masspole_and_gravity() -> None:
    """Masspole +0.1 a step is tracked to float32 precision with its slope; the gravity random walk closely."""
    g_err, m_err, est = cartpole_run(0)
    assert float(np.max(np.abs(m_err[3:]))) < 1e-3  # a stale masspole is off by up to 10
    assert est.trend()["masspole"] == pytest.approx(0.1, abs=1e-4)
    assert float(np.sqrt(np.mean(g_err**2))) < 0.3  # measured ~0.1; the walk's s.d. is ~3.3 by step 100
    level = est.params().masspole
    assert est.params(ahead=5).masspole == pytest.approx(level + 0.5, abs=1e-3)


def test_cartpole_per_transition_is_exact() -> None:
    """One float64 transition gives gravity and masspole to rounding (closed form of gymnasium's step)."""
    params = CartPoleParams(gravity=17.0, masspole=0.7)
    est = CartPoleDrift(CartPoleParams())
    state = CartPoleState(0.1, -0.3, 0.05, 0.4)
    nxt, _, _ = step(params, state, 1)
    g, var_g, m, var_m = est.per_transition(state, 1, nxt)
    assert g == pytest.approx(17.0, rel=1e-9) and m == pytest.approx(0.7, rel=1e-9)
    assert 0 < var_g < 1e-4 and 0 < var_m < 1e-4
    assert est.per_transition(state, 1, CartPoleState(5.0, 0.0, 0.0, 0.0)) is None  # not one Euler step


def test_same_transitions_same_numbers() -> None:
    a = cartpole_run(7, steps=40)
    b = cartpole_run(7, steps=40)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    la, _ = lake_run(2, lambda t: 1.0 - 0.0025 * t, 80)
    lb, _ = lake_run(2, lambda t: 1.0 - 0.0025 * t, 80)
    assert np.array_equal(la, lb)


def test_reset_and_start_values() -> None:
    """Before any transition (and after reset) the estimate is the start params with no trend."""
    est = drift_estimator("frozenlake", FrozenLakeParams.from_p(0.8))
    assert est.params() == FrozenLakeParams.from_p(0.8) and est.trend() == {"p": 0.0}
    cart = drift_estimator("cartpole")
    assert cart.params() == CartPoleParams() and cart.trend() == {"gravity": 0.0, "masspole": 0.0}
    _, _, run = cartpole_run(1, steps=10)
    run.reset()
    assert run.params() == CartPoleParams() and run.t == 0


@pytest.mark.parametrize(
    ("env", "options", "field"),
    [
        ("frozenlake", {"half_life": 0}, "half_life"),
        ("frozenlake", {"half_life": {"q": 3.0}}, "half_life"),
        ("cartpole", {"trend": {"gravity": "yes"}}, "trend"),
        ("cartpole", {"window": 1}, "window"),
        ("cartpole", {"noise_floor": -1.0}, "noise_floor"),
        ("frozenlake", {"split": "unequal"}, "split"),
        ("cliffwalking", {"prior": -1}, "prior"),
        ("lunarlander", {}, "env"),
    ],
)
def test_bad_options_name_the_field(env: str, options: dict, field: str) -> None:
    with pytest.raises(ParamError) as info:
        drift_estimator(env, None, **options)
    assert info.value.field == field


def test_lake_pooled_over_episodes_by_episode_step() -> None:
    """A schedule that restarts every episode (p = 1 - 0.025 (t + 1) at episode step t, as NS-Gym plays it):
    one estimator told the episode step learns p(t) from many short episodes; per-episode fits cannot."""
    rng = np.random.default_rng(9)
    pooled = drift_estimator("frozenlake", FrozenLakeParams(desc=LAKE4))
    for _ in range(150):
        state, t, done = TabularState(0, 0), 0, False
        while not done and t < 30:
            p = max(0.0, 1.0 - 0.025 * (t + 1))
            nxt, _, done = make_model("frozenlake", FrozenLakeParams.from_p(p, desc=LAKE4)).step(state, int(
                action := rng.integers(4)), rng)
            pooled.observe(state, int(action), nxt, t=t)
            state, t = nxt, t + 1
    for t in (0, 6, 12):
        pooled.observe(TabularState(5, 0), 0, TabularState(5, 0), t=t)  # a hole: no information, sets the clock
        assert abs(pooled.params().p - (1.0 - 0.025 * (t + 1))) < 0.06
    assert pooled.trend()["p"] == pytest.approx(-0.025, abs=0.01)
    with pytest.raises(ParamError) as info:
        pooled.observe(TabularState(0, 0), 0, TabularState(0, 0), t=-1)
    assert info.value.field == "t"


@pytest.mark.parametrize("options", [{}, {"window": 8}, {"half_life": 50.0, "trend": True}])
def test_cartpole_running_fit_equals_the_direct_fit(options: dict) -> None:
    """The fit kept up to date at every transition equals the fit computed afresh over the window, step
    by step, past the window's length and across a reset."""
    rng = np.random.default_rng(4)
    est = drift_estimator("cartpole", CartPoleParams(), **options)
    params, state = CartPoleParams(), initial(CartPoleParams(), rng)
    for t in range(150):
        if t == 90:
            est.reset_episode()
        params = CartPoleParams(gravity=9.8 + 0.05 * t, masspole=0.1 + 0.02 * t)
        action = int(rng.integers(2))
        nxt, _, done = step(params, state, action)
        est.observe(np.float32(state).astype(float), action, np.float32(nxt).astype(float))
        got, want = est._solve(), est.direct_solve()
        for key in want:
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-9), (t, key)
        state = initial(params, rng) if done else nxt
    assert est._running
    est.observe(np.float32(state).astype(float), 0, np.float32(step(params, state, 0)[0]).astype(float), t=3)
    assert not est._running and est._solve() == est.direct_solve()  # pooled by step: the direct fit


# -- compiled models: every transition solved through the model's own step ---------------------------


@pytest.mark.parametrize("env,key,rate", [("acrobot", "link_mass_2", 0.01), ("mountaincar", "force", -2e-6)])
def test_the_compiled_drift_estimator_tracks_a_drifting_key_and_its_trend(env, key, rate):
    from agent.envs import get, make_drift_estimator

    spec = get(env)
    p0 = spec.make_params({})
    est = make_drift_estimator(env, p0)
    rng = np.random.default_rng(0)
    state = spec.make_model(p0).initial(rng)
    for t in range(120):
        model = spec.make_model(spec.make_params({key: str(getattr(p0, key) + rate * t)}))
        a = int(rng.integers(3))
        nxt, _, term = model.step(state, a, None)
        est.observe(state, a, nxt)
        state = model.initial(rng) if term else nxt
    truth = getattr(p0, key) + rate * 119
    assert getattr(est.params(), key) == pytest.approx(truth, rel=1e-4)
    assert est.trend()[key] == pytest.approx(rate, rel=1e-3)
    other = [k for k in est.keys if k != key][0]
    assert getattr(est.params(), other) == pytest.approx(getattr(p0, other), rel=1e-4)


def test_a_key_a_transition_says_nothing_about_gets_no_weight():
    """MountainCar's force is unidentified when the action is "no push" (a = 1): only gravity is read."""
    from agent.envs import get, make_drift_estimator

    spec = get("mountaincar")
    p0 = spec.make_params({})
    est = make_drift_estimator("mountaincar", p0)
    model = spec.make_model(spec.make_params({"force": "0.002", "gravity": "0.003"}))
    state = (-0.5, 0.01)
    for _ in range(20):
        nxt, _, _ = model.step(state, 1, None)
        est.observe(state, 1, nxt)
        state = nxt
    assert est.params().gravity == pytest.approx(0.003, rel=1e-6)
    assert est.params().force == pytest.approx(0.001, rel=1e-3)  # the prior: nothing contradicts it


def test_a_transition_the_model_cannot_explain_is_skipped_not_raised():
    """A state pair that is no transition (an episode boundary, a glitch) gives no row: the estimate stays."""
    from agent.envs import get, make_drift_estimator

    spec = get("acrobot")
    est = make_drift_estimator("acrobot", spec.make_params({}))
    est.observe((0.0, 0.0, 0.0, 0.0), 0, (3.0, -2.0, 9.0, -20.0))
    assert est.skipped == 1 and est.params() == spec.make_params({})
