"""A Stable-Baselines3 PPO with VecNormalize as a stale continuous policy (agent.policies.ppo): exported as SB3 acts and
values, kept as numbers, and used by the box search with Q_stale = r + γ·V_stale(s')."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agent.models.base import ParamError
from agent.models.continuous import BoxModel
from agent.policies.ppo import load_ppo, save_ppo
from agent.policies.sb3 import load_policy, stale_policy
from agent.search.batched import batched_values
from agent.search.types import ContinuousConfig

SHIPPED_ANT = Path(__file__).resolve().parents[3] / "agent" / "checkpoints" / "ppo_ant.npz"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A few hundred PPO steps on Pendulum under VecNormalize, saved as SB3 saves it (the template's file names)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    folder = tmp_path_factory.mktemp("ppo")
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    model.save(folder / "ppo_pend")
    venv.save(str(folder / "ppo_pend_vecnormalize.pkl"))
    return model, venv, folder / "ppo_pend.zip"


@pytest.mark.slow  # trains a few hundred PPO steps (seconds)
def test_a_ppo_is_exported_as_sb3_acts_and_values_in_reward_units(trained, tmp_path) -> None:
    import torch

    model, venv, path = trained
    policy = stale_policy(str(path))  # its VecNormalize found beside it
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, (5, 3)).astype(np.float32)
    norm = venv.normalize_obs(obs)
    want, _ = model.predict(norm, deterministic=True)
    assert np.allclose(policy.mean_action(obs.astype(np.float64)), want, atol=1e-5)
    with torch.no_grad():
        v = model.policy.predict_values(torch.as_tensor(norm)).numpy()[:, 0]
    scale = float(np.sqrt(venv.ret_rms.var + venv.epsilon))
    assert np.allclose(policy.values(obs.astype(np.float64)), v * scale, rtol=1e-5)
    back = load_policy(save_ppo(policy, tmp_path / "p.npz"))
    assert np.array_equal(back.mean_action(obs.astype(np.float64)), policy.mean_action(obs.astype(np.float64)))
    assert back.value_scale == policy.value_scale and np.array_equal(back.obs_mean, policy.obs_mean)
    with pytest.raises(ParamError, match="vec_normalize"):
        load_ppo(path, tmp_path / "missing.pkl")


@pytest.mark.slow
def test_q_stale_of_a_ppo_is_the_reward_then_the_discounted_value(trained) -> None:
    from agent.models import pendulum as P

    policy = stale_policy(str(trained[2]))
    params = P.PendulumParams(m=1.5)
    model = BoxModel(P.DYNAMICS, params, params.as_array())
    s, cands = np.array([2.0, -0.3]), np.array([[-1.5], [0.0], [1.9]])
    g, q, steps = batched_values(model, ContinuousConfig(depth=3), s, cands, policy, 1 << 30)
    for k, a in enumerate(cands):
        s1, r0, _ = model.step(s, a)
        assert q[k] == pytest.approx(r0 + policy.gamma * float(policy.values(model.observe(s1))), rel=1e-9)
        s2, r1, _ = model.step(s1, policy.mean_action(model.observe(s1)))
        s3, r2, _ = model.step(s2, policy.mean_action(model.observe(s2)))
        want = r0 + policy.gamma * r1 + policy.gamma**2 * r2 + policy.gamma**3 * float(policy.values(model.observe(s3)))
        assert g[k] == pytest.approx(want, rel=1e-9)
    assert steps == 9


def test_the_shipped_ant_ppo_acts_inside_the_box() -> None:
    policy = load_policy(SHIPPED_ANT)
    obs = np.random.default_rng(0).normal(size=(3, policy.obs_dim))
    a = policy.mean_action(obs)
    assert a.shape == (3, 8) and np.all(np.abs(a) <= 1.0) and policy.gamma == 0.98 and policy.value_scale > 1.0
