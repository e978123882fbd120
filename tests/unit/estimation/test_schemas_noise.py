"""Params on the wire and the change detector's noise model."""

from __future__ import annotations

import numpy as np
import pytest

from agent.envs import get as get_env
from agent.envs import make_params, noisy_estimate
from agent.models import ParamError
from schemas import params_to_dict


@pytest.mark.parametrize(("env", "sets"), [("cartpole", {"gravity": "20"}), ("frozenlake", {"slip": "0.7,0.2,0.1"}),
                                           ("cliffwalking", {"p": "0.3"})])
def test_params_round_trip(env: str, sets: dict) -> None:
    p = make_params(env, sets)
    assert get_env(env).params_from_dict(params_to_dict(p)) == p


@pytest.mark.parametrize(
    ("env", "data", "field"),
    [
        ("cartpole", {"gravity": -1.0}, "gravity"),
        ("cartpole", {"masspole": 1e308}, "masspole"),
        ("cartpole", {"gravity": "9.8"}, "gravity"),
        ("cartpole", {"wind": 1.0}, "wind"),
        ("frozenlake", {"slip": [0.5, 0.5, 0.5]}, "slip"),
        ("frozenlake", {"slip": [float("nan"), 0.5, 0.5]}, "slip[0]"),
        ("cliffwalking", {"p": 1.5}, "p"),
        ("pong", {}, "env"),
    ],
)
def test_bad_params_rejected_naming_the_field(env: str, data: dict, field: str) -> None:
    with pytest.raises(ParamError) as e:
        get_env(env).params_from_dict(data)
    assert e.value.field == field


def test_noisy_estimate_is_seeded_and_clipped() -> None:
    true = make_params("cartpole", {"gravity": "9.8"})
    a = noisy_estimate("cartpole", true, {"gravity": 1.0}, np.random.default_rng(1))
    b = noisy_estimate("cartpole", true, {"gravity": 1.0}, np.random.default_rng(1))
    assert a == b and a.gravity != true.gravity and a.masspole == true.masspole
    many = [noisy_estimate("cartpole", true, {"gravity": 10.0}, np.random.default_rng(i)).gravity for i in range(200)]
    assert min(many) > 0 and abs(np.mean(many) - 9.8) < 2.0
    lake = noisy_estimate("frozenlake", make_params("frozenlake", {"p": "0.99"}), {"p": 0.5}, np.random.default_rng(0))
    assert 0 <= lake.p <= 1 and abs(sum(lake.slip) - 1) < 1e-9
    with pytest.raises(ParamError, match="tau"):
        noisy_estimate("cartpole", true, {"tau": 0.1}, np.random.default_rng(0))
