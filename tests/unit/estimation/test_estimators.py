"""The change detector's estimate mode: transition estimators driven by the real worlds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from agent.envs import default_params, make_estimator, make_params, make_world
from agent.estimation.estimators import CartPoleEstimator, Estimate, TabularEstimator
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams, CartPoleState
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import TabularState


def drive(
    env: str, after: Any | None, *, before: int, post: int, seed: int, start: Any | None = None, transform: Any = None
) -> tuple[list[Estimate], Any, int]:
    """Random actions on the real world; the params become ``after`` at the first transition at or past
    ``before`` that is mid-episode. Returns the announcements, the estimator and the change index."""
    start = start if start is not None else default_params(env)
    world = make_world(env, start)
    est = make_estimator(env, start)
    rng = np.random.default_rng(seed)
    n_actions = 2 if env == "cartpole" else 4
    world.reset(seed=seed)
    episode, changed_at, out, t = 0, -1, [], 0
    while t < before + post if changed_at < 0 else t < changed_at + post:
        if after is not None and changed_at < 0 and t >= before and world.t >= 2:
            world.set_params(after)
            changed_at = t
        s = world.model_state()
        a = int(rng.integers(n_actions))
        _, _, term, trunc = world.step(a)
        s2 = world.model_state()
        if transform is not None:
            s, s2 = transform(s), transform(s2)
        e = est.observe(s, a, s2)
        if e is not None:
            out.append(e)
        t += 1
        if term or trunc:
            episode += 1
            world.reset(seed=seed * 7919 + episode)
            est.reset_episode()
    return out, est, changed_at


# -------------------------------------------------------------------------------------------- cartpole


@pytest.mark.parametrize(
    ("sets", "key", "value"),
    [
        ({"gravity": "20"}, "gravity", 20.0),
        ({"gravity": "50"}, "gravity", 50.0),
        ({"masspole": "1.0"}, "masspole", 1.0),
    ],
)
def test_cartpole_change_detected_in_a_few_transitions_and_estimated_exactly(
    sets: dict, key: str, value: float
) -> None:
    for seed in (0, 1):
        ests, est, at = drive("cartpole", make_params("cartpole", sets), before=300, post=200, seed=seed)
        assert at >= 300
        assert all(e.t >= at for e in ests), "false alarm before the change"
        assert len(ests) == 1, "one change, one announcement"
        e = ests[0]
        assert e.t - at + 1 == 3  # the CUSUM fires on the first changed transition; the fit waits for 3
        assert e.change_at == at and e.delay() == 3
        truth = make_params("cartpole", sets)
        # the world is deterministic: far inside the 1% the brief asks for
        assert abs(e.params.gravity - truth.gravity) <= 1e-6 * truth.gravity
        assert abs(e.params.masspole - truth.masspole) <= 1e-6 * truth.masspole
        assert getattr(e.params, key) == pytest.approx(value, rel=1e-9)
        assert e.sigma[key] < 1e-2 * value and e.n == 3 and e.statistic > est.threshold
        assert est.current == e.params and isinstance(e.params, CartPoleParams)


def test_cartpole_no_false_alarm_over_a_long_stationary_run() -> None:
    ests, est, _ = drive("cartpole", None, before=3000, post=0, seed=3)
    assert ests == [] and est.skipped == 0 and not est.suspected and est.episodes > 10


def test_cartpole_float32_states_stay_inside_the_noise_floor() -> None:
    """States rounded to float32 (as gymnasium's observations are) neither alarm nor spoil the fit."""

    def f32(s: CartPoleState) -> CartPoleState:
        return CartPoleState(*(float(np.float32(v)) for v in s))

    ests, _, at = drive(
        "cartpole", make_params("cartpole", {"gravity": "20"}), before=500, post=100, seed=4, transform=f32
    )
    assert len(ests) == 1 and ests[0].t >= at
    assert abs(ests[0].params.gravity - 20.0) < 0.01 * 20.0
    assert abs(ests[0].params.masspole - 0.1) < 0.01 * 0.1


def test_cartpole_spliced_transition_is_skipped_not_an_alarm() -> None:
    est = CartPoleEstimator()
    end = CartPoleState(0.3, 1.0, 0.2, 1.5)
    fresh = CartPoleState(0.01, -0.02, 0.03, 0.0)  # a new episode's start state, not one Euler step on
    assert est.observe(end, 1, fresh) is None
    assert est.skipped == 1 and not est.suspected


def test_cartpole_residuals_vanish_under_the_true_params() -> None:
    world = make_world("cartpole")
    world.reset(seed=5)
    est = CartPoleEstimator()
    for a in (0, 1, 1, 0, 1):
        s = world.model_state()
        world.step(a)
        r = est.residual(s, a, world.model_state())
        assert max(abs(r[0]), abs(r[1])) < 1e-12
        stale = est.residual(s, a, world.model_state(), CartPoleParams(gravity=20.0))
        assert max(abs(stale[0]), abs(stale[1])) > 1e-8


# --------------------------------------------------------------------------------------------- tabular


@pytest.mark.parametrize(
    ("env", "sets", "tol"),
    [
        ("frozenlake", {"p": "19/30"}, 0.07),
        ("frozenlake", {"p": "0.8"}, 0.07),
        ("frozenlake", {"slip": "0.8,0.2,0"}, 0.07),
        ("cliffwalking", {"p": "0.2"}, 0.07),
    ],
)
def test_tabular_change_detected_and_slip_estimated(env: str, sets: dict, tol: float) -> None:
    truth = make_params(env, sets)
    delays = []
    for seed in (0, 1, 2):
        ests, est, at = drive(env, truth, before=300, post=700, seed=seed)
        assert all(e.t >= at for e in ests), "false alarm before the change"
        assert ests, "change not detected"
        e = ests[0]
        delays.append(e.t - at + 1)
        assert abs(e.change_at - at) <= 30  # the change point is found
        if env == "frozenlake":
            assert isinstance(e.params, FrozenLakeParams) and math.fsum(e.params.slip) == pytest.approx(1.0)
            for got, want, key in zip(e.params.slip, truth.slip, ("p", "q1", "q2"), strict=True):
                assert abs(got - want) <= tol, (key, got, want)
                assert 0.0 < e.sigma[key] <= est.max_se
        else:
            assert abs(e.params.p - truth.p) <= tol
            assert 0.0 < e.sigma["p"] <= est.max_se
        assert e.statistic > est.threshold and e.n >= est.min_count
    # detection delay in transitions: the test fires within tens; the announcement waits for the fit
    assert max(delays) <= 450, delays


@pytest.mark.parametrize(
    ("env", "sets"),
    [
        ("frozenlake", {"p": "19/30"}),
        ("frozenlake", {"slip": "0.5,0.3,0.2"}),
        ("cliffwalking", {"p": "0.2"}),
        ("frozenlake", {}),
        ("cliffwalking", {}),
    ],
)
def test_tabular_no_false_alarm_when_belief_is_the_truth(env: str, sets: dict) -> None:
    params = make_params(env, sets)
    for seed in (10, 11):
        ests, est, _ = drive(env, None, before=1500, post=0, seed=seed, start=params)
        assert ests == [], [e.params for e in ests]
        assert est.impossible == 0


def test_frozenlake_return_to_deterministic_is_detected_quickly() -> None:
    ests, _, at = drive(
        "frozenlake",
        make_params("frozenlake", {}),
        before=300,
        post=400,
        seed=0,
        start=make_params("frozenlake", {"p": "19/30"}),
    )
    assert ests and ests[0].t >= at and ests[0].t - at < 200
    assert ests[0].params.p > 0.95


def test_tabular_impossible_and_uninformative_transitions_are_skipped() -> None:
    lake = make_estimator("frozenlake", FrozenLakeParams())
    assert lake.observe(TabularState(0, 0), 2, TabularState(8, 1)) is None  # no move reaches 8 from 0
    assert lake.impossible == 1 and lake.skipped == 1
    cliff = make_estimator("cliffwalking", make_params("cliffwalking", {}))
    assert cliff.observe(TabularState(24, 0), 2, TabularState(36, 1)) is None  # DOWN: slip changes nothing
    assert cliff.skipped == 1 and cliff.impossible == 0 and cliff._n == 0


def test_frozenlake_corner_counts_do_not_bias_the_fit() -> None:
    """From the start corner, LEFT and UP have two slots landing on the same cell. Feeding only such
    transitions (p = 0.6, q1 = 0.3, q2 = 0.1) must still give the right coarsened MLE."""
    est = make_estimator("frozenlake", FrozenLakeParams.from_p(1.0))
    rng = np.random.default_rng(0)
    codes = np.zeros(8)
    types = np.zeros(8)
    slip = (0.6, 0.3, 0.1)
    for _ in range(4000):
        a = int(rng.choice([0, 3]))
        k = int(rng.choice(3, p=slip))
        nxt = int(est._nxt[0, a, k])
        codes[est.outcome_set(TabularState(0, 0), a, TabularState(nxt, 1))] += 1
        types[est._ptype[0, a]] += 1
    pi, se, _ = est._fit(codes, types)
    assert np.allclose(pi, slip, atol=0.04)
    assert np.all(se > 0) and np.all(se < 0.05)


# ------------------------------------------------------------------------------------------- interface


def test_make_estimator_per_env() -> None:
    assert isinstance(make_estimator("cartpole", default_params("cartpole")), CartPoleEstimator)
    lake = make_estimator("frozenlake")
    assert isinstance(lake, TabularEstimator) and lake.current == default_params("frozenlake")
    with pytest.raises(ParamError) as e:
        make_estimator("lunarlander", default_params("lunarlander"))
    assert e.value.field == "mode" and "cartpole, frozenlake, cliffwalking" in str(e.value)
    with pytest.raises(ParamError) as e:
        make_estimator("pong")
    assert e.value.field == "env"
    with pytest.raises(ParamError):
        make_estimator("frozenlake", max_se=0.0)


def test_reset_episode_and_estimate_delay() -> None:
    est = make_estimator("cliffwalking")
    est.reset_episode()
    est.reset_episode()
    assert est.episodes == 2 and est.t == 0
    assert (
        Estimate(
            params=default_params("cliffwalking"), sigma={"p": 0.1}, n=5, statistic=40.0, change_at=10, t=19
        ).delay()
        == 10
    )


def test_cartpole_unidentified_gravity_reports_finite_full_uncertainty() -> None:
    """With the pole exactly upright gravity does not enter the step: its s.e. is 100 %, finite."""
    est = CartPoleEstimator()
    row = [0.0, 0.0, 0.0, 10.0, 0.2 * 10 / 1.1, -0.02 * 15 / 1.1, 0.0]  # theta = theta_dot = 0
    fit = est._fit(np.array([row] * 3))
    sd = np.sqrt(np.diag(fit.cov))
    assert np.all(np.isfinite(sd)) and sd[0] == pytest.approx(fit.gravity)
