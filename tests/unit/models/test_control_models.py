"""Acrobot and MountainCar as compiled models: step for step against gymnasium's own envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agent.envs import get
from agent.models.base import ParamError

CASES = [
    ("acrobot", "Acrobot-v1", {}),
    ("acrobot", "Acrobot-v1", {"link_mass_1": "2", "link_mass_2": "2", "link_length_1": "1.3", "link_moi": "0.7"}),
    ("acrobot", "Acrobot-v1", {"dt": "0.1", "link_com_pos_2": "0.7", "max_vel_2": "20"}),
    ("mountaincar", "MountainCar-v0", {}),
    ("mountaincar", "MountainCar-v0", {"force": "0.0006", "gravity": "0.003"}),
]


@pytest.mark.parametrize("env,gym_id,sets", CASES)
def test_each_step_matches_gymnasium(env: str, gym_id: str, sets: dict) -> None:
    """From gymnasium's state, one model step gives gymnasium's next state (within 1e-12; Acrobot's cos and
    sin are numpy's there and libm's here), reward and termination, over random actions and episodes."""
    spec = get(env)
    params = spec.make_params(sets)
    model = spec.make_model(params)
    world = spec.make_world(params)
    rng = np.random.default_rng(7)
    steps = 0
    for ep in range(4):
        world.reset(seed=ep)
        assert world.model_state() == pytest.approx(model.initial(np.random.default_rng(ep)), abs=0)
        for _ in range(500):
            a = int(rng.integers(3))
            nxt, r, term = model.step(world.model_state(), a, None)
            _, wr, wterm, trunc = world.step(a)
            np.testing.assert_allclose(nxt, world.model_state(), rtol=0, atol=1e-12)
            assert (r, term) == (wr, wterm)
            steps += 1
            if wterm or trunc:
                break
    assert steps > 400


def test_the_world_is_gymnasiums_env_with_its_attributes_set() -> None:
    world = get("acrobot").make_world(get("acrobot").make_params({"link_mass_2": "3"}))
    assert isinstance(world.env.unwrapped, gym.envs.classic_control.AcrobotEnv)
    assert world.env.unwrapped.LINK_MASS_2 == 3.0
    world.set_params(get("acrobot").make_params({"dt": "0.1"}))
    assert world.env.unwrapped.dt == 0.1 and not hasattr(world.env.unwrapped, "DT")
    car = get("mountaincar").make_world(get("mountaincar").make_params({"force": "0.002"}))
    assert car.env.unwrapped.force == 0.002


def test_a_bad_param_names_its_field_and_range() -> None:
    with pytest.raises(ParamError, match="link_mass_1.*range"):
        get("acrobot").make_params({"link_mass_1": "-1"})
    with pytest.raises(ParamError, match="force"):
        get("mountaincar").make_params({"force": "nan"})


def test_initial_none_is_the_seed_0_start() -> None:
    for env in ("acrobot", "mountaincar"):
        model = get(env).make_model()
        assert model.initial(None) == model.initial(np.random.default_rng(0))
