"""Params validation and the basic facts of each model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.envs import make_model, make_params
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams
from agent.models.cliffwalking import CliffParams
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import TabularState


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("gravity", {"gravity": -9.8}),
        ("gravity", {"gravity": float("nan")}),
        ("masspole", {"masspole": 1e308}),
        ("masspole", {"masspole": 0.0}),
        ("tau", {"tau": float("inf")}),
        ("length", {"length": "long"}),
    ],
)
def test_cartpole_bad_params_name_the_field(field: str, kwargs: dict) -> None:
    with pytest.raises(ParamError) as e:
        CartPoleParams(**kwargs)
    assert e.value.field == field
    assert field in str(e.value)


def test_cartpole_derived_masses_follow_masspole() -> None:
    p = CartPoleParams(masspole=1.2, length=0.5)
    assert p.total_mass == pytest.approx(2.2)
    assert p.polemass_length == pytest.approx(0.6)


def test_frozenlake_slip_validation() -> None:
    with pytest.raises(ParamError, match=r"slip\[0\]"):
        FrozenLakeParams(slip=(1.2, -0.1, -0.1))
    with pytest.raises(ParamError, match="sum to 1"):
        FrozenLakeParams(slip=(0.833, 0.083, 0.083))
    with pytest.raises(ParamError, match="map"):
        FrozenLakeParams(desc=("SHX", "FFF", "HFG"))
    with pytest.raises(ParamError, match="map"):
        FrozenLakeParams(desc=("SH", "FFF"))
    p = FrozenLakeParams.from_p(19 / 30)
    assert math.fsum(p.slip) == pytest.approx(1.0, abs=1e-12)
    assert p.slip[1] == p.slip[2]


def test_cliff_validation() -> None:
    with pytest.raises(ParamError, match=r"p: .*\[0.0, 1.0\]"):
        CliffParams(p=1.5)


def test_set_parsing() -> None:
    assert make_params("frozenlake", {"p": "19/30"}).slip[0] == pytest.approx(19 / 30)
    assert make_params("frozenlake", {"slip": "0.8,0.15,0.05"}).slip == (0.8, 0.15, 0.05)
    assert make_params("cartpole", {"gravity": "50"}).gravity == 50.0
    with pytest.raises(ParamError, match="wind"):
        make_params("cartpole", {"wind": "3"})
    with pytest.raises(ParamError, match="gravity"):
        make_params("cartpole", {"gravity": "heavy"})
    with pytest.raises(ParamError, match="env"):
        make_params("pong", {})


def test_cliff_paths_pay_by_move_count() -> None:
    m = make_model("cliffwalking", CliffParams(p=0.0))
    rng = np.random.default_rng(0)
    s = m.initial(rng)
    total, done = 0.0, False
    for a in [0] + [1] * 11 + [2]:  # up, 11 x right, down: the 13-move path
        s, r, done = m.step(s, a, rng)
        total += r
    assert done and s.cell == 47 and total == pytest.approx(0.88)
    # walking into the cliff ends the episode with nothing
    s, r, done = m.step(TabularState(36, 0), 1, rng)
    assert done and r == 0.0 and s.cell == 37


def test_frozenlake_holes_and_goal() -> None:
    m = make_model("frozenlake", FrozenLakeParams())
    rng = np.random.default_rng(0)
    s, r, done = m.step(m.initial(rng), 2, rng)  # RIGHT from S falls into the hole at 1
    assert (s.cell, r, done) == (1, 0.0, True)
    s, r, done = m.step(TabularState(5, 3), 1, rng)  # DOWN from 5 reaches the goal at 8
    assert (s.cell, r, done) == (8, 1.0, True)


def test_model_step_is_pure() -> None:
    m = make_model("cartpole", CartPoleParams(gravity=20.0))
    s0 = m.initial(np.random.default_rng(1))
    a = m.step(s0, 1, None)
    b = m.step(s0, 1, None)
    assert a == b and a[0] != s0


def test_initial_none_is_the_seed_0_start_on_every_model() -> None:
    """``model.initial(None)`` (the README's idiom) works on every registered model, the same start each time."""
    import numpy as np

    from agent import env_names, get_env

    for name in env_names():
        model = get_env(name).make_model()
        first = model.initial(None)
        assert model.key(model.initial(None)) == model.key(first), name
        assert model.key(model.initial(np.random.default_rng(0))) == model.key(first), name
