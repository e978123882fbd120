"""MountainCarContinuous-v0 as a compiled model (agent.models.mountaincar_continuous): step for step against
gymnasium's env, and the shipped stale SAC policy for it (agent/checkpoints/sac_mountaincar_continuous.npz)."""

from __future__ import annotations

import math
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.classic_control import continuous_mountain_car

from agent.models import ParamError
from agent.models import mountaincar_continuous as M
from agent.policies.sb3 import load_policy

SHIPPED = Path(__file__).resolve().parents[3] / "agent" / "checkpoints" / "sac_mountaincar_continuous.npz"
GYM_GRAVITY = 0.0025  # the literal in gymnasium's step


def _gym_env(sets: dict[str, float], monkeypatch: pytest.MonkeyPatch) -> gym.Env:
    """gymnasium's env with ``sets`` applied as its attributes; ``gravity`` (a literal in its step) through a
    stand-in for its module's ``math`` whose ``cos`` is scaled by ``gravity / 0.0025``."""
    env = gym.make("MountainCarContinuous-v0").unwrapped
    env.reset(seed=3)
    for k, v in sets.items():
        if k != "gravity":
            setattr(env, k, v)
    if "gravity" in sets:
        scale = sets["gravity"] / GYM_GRAVITY
        shim = types.SimpleNamespace(cos=lambda x: scale * math.cos(x), pow=math.pow)
        monkeypatch.setattr(continuous_mountain_car, "math", shim)
    return env


@pytest.mark.parametrize("sets", [{}, {"power": 0.0015 * 0.6}, {"power": 0.002, "gravity": 0.003,
                                                                 "max_speed": 0.06, "goal_velocity": 0.01}])
def test_the_compiled_mountaincar_continuous_steps_as_gymnasiums(sets, monkeypatch) -> None:
    """State, reward and termination step for step against gymnasium's env with the same attributes, each step from
    the same state, forces past the clip included, over episodes from states across the box (so that the left wall
    and the goal are both met). gymnasium keeps its state in float32 (and multiplies the float32 force by ``power``
    in float32), the model in float64: the states part by a float32 rounding, ≤ 1e-7 here; the reward is the same
    double (it charges the float32 action, which the model is given)."""
    env = _gym_env(sets, monkeypatch)
    fp = M.MountainCarContinuousParams(**sets).as_array()
    rng = np.random.default_rng(0)
    out, goals, walls = np.empty(2), 0, 0
    for _ in range(12):
        s = rng.uniform([-1.2, -0.07], [0.4, 0.07])
        for _ in range(300):
            u = (1.5 * np.sign(s[1]) + rng.normal(0.0, 0.8, 1)).astype(np.float32)
            env.state = s.copy()
            _, r, term, _, _ = env.step(u)
            reward = M.step(fp, s, u.astype(np.float64), out)
            assert np.allclose(out, env.state, rtol=0.0, atol=1e-7)
            assert reward == pytest.approx(r, rel=1e-12, abs=1e-12) and M.terminal(fp, out) == term
            walls += out[0] == fp[3]
            s = out.copy()
            if term:
                goals += 1
                break
    assert goals >= 3 and walls >= 1


def test_the_start_and_observation_are_gymnasiums() -> None:
    env = gym.make("MountainCarContinuous-v0")
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        start = M.initial(np.random.default_rng(seed))
        assert start[1] == 0.0 and -0.6 <= start[0] <= -0.4
        seen = np.empty(2)
        M.observe(start, seen)
        assert np.array_equal(seen, start)
    assert env.spec.max_episode_steps == M.MAX_STEPS
    assert M.MountainCarContinuousParams().to_dict() == {
        "power": 0.0015, "gravity": 0.0025, "max_speed": 0.07, "min_position": -1.2, "max_position": 0.6,
        "goal_position": 0.45, "goal_velocity": 0.0}


@pytest.mark.parametrize("field,value", [("power", 0.0), ("power", float("nan")), ("max_speed", -1.0),
                                         ("gravity", 2.0), ("goal_position", 0.7), ("goal_position", -1.3)])
def test_out_of_range_params_are_refused_naming_the_field(field, value) -> None:
    with pytest.raises(ParamError, match=field):
        M.MountainCarContinuousParams(**{field: value})


def test_the_shipped_stale_policy_reaches_the_goal_of_the_stationary_model() -> None:
    """The shipped SAC policy's mean action drives the compiled model (stationary params) from a fixed start to the
    goal within gymnasium's 999 steps."""
    policy = load_policy(SHIPPED)
    assert policy.obs_dim == 2 and policy.act_dim == 1
    fp = M.MountainCarContinuousParams().as_array()
    s, out = np.array([-0.5, 0.0]), np.empty(2)
    total = 0.0
    for _ in range(M.MAX_STEPS):
        total += M.step(fp, s, policy.mean_action(s), out)
        s = out.copy()
        if M.terminal(fp, s):
            break
    assert M.terminal(fp, s) and total > 90.0


@pytest.mark.parametrize("pair,named", [("bogus=1", "bogus"), ("use_sde=true", "use_sde"), ("train_freq", "KEY=VALUE"),
                                        ('action_noise={"kind": "pink", "sigma": 1}', "action_noise"),
                                        ('action_noise={"kind": "ou"}', "action_noise"),
                                        ('action_noise={"kind": ["ou"], "sigma": 1}', "action_noise"),
                                        ("action_noise=[0.5]", "action_noise"),
                                        pytest.param("ent_coef=hello", "ent_coef", marks=pytest.mark.slow)])
def test_train_sac_refuses_a_bad_sac_keyword_naming_sac_before_training(pair, named, tmp_path, capsys) -> None:
    """``pamcts train sac --sac KEY=VALUE``: a keyword that is not SAC's (or that the exporter cannot read, gSDE), a
    malformed pair or noise, or a value SB3 refuses (SAC constructed, not trained: slow for importing torch) exits 2
    naming ``sac``, and nothing is written."""
    from agent.cli import main

    code = main(["train", "sac", "--gym-env", "MountainCarContinuous-v0", "--steps", "100", "--sac", pair,
                 "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and "error: sac" in err and named in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_the_action_noise_keyword_becomes_sb3s_noise() -> None:
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    from agent.policies.sb3 import _sac_objects

    ou = _sac_objects({"action_noise": {"kind": "ou", "sigma": 0.5, "theta": 0.3}, "ent_coef": 0.1}, 1)
    assert isinstance(ou["action_noise"], OrnsteinUhlenbeckActionNoise) and ou["ent_coef"] == 0.1
    assert ou["action_noise"]._theta == 0.3 and np.array_equal(ou["action_noise"]._sigma, [0.5])
    normal = _sac_objects({"action_noise": {"kind": "normal", "sigma": 0.2}}, 2)["action_noise"]
    assert isinstance(normal, NormalActionNoise) and normal().shape == (2,)
