"""Continuous-action PA-MCTS (agent.search.continuous) on the compiled Pendulum (agent.models.pendulum), with a
stale SAC policy exported from Stable-Baselines3 (agent.policies.sb3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agent.models import ParamError
from agent.models import pendulum as P
from agent.models.continuous import BoxModel
from agent.pamcts import Candidates, ContinuousPAMCTS
from agent.policies.dqn.inference import forward
from agent.policies.sb3 import _unpack, load_policy, save_policy
from agent.search.continuous import ContinuousConfig, ContinuousSearch, candidate_values
from agent.search.types import Budget

SHIPPED = Path(__file__).resolve().parents[3] / "agent" / "checkpoints" / "sac_pendulum.npz"


@pytest.fixture(scope="module")
def policy():
    return load_policy(SHIPPED)


@pytest.mark.parametrize("sets", [{}, {"m": 2.0}, {"l": 1.5, "g": 9.81}])
def test_the_compiled_pendulum_steps_as_gymnasiums(sets) -> None:
    """State and reward step for step against gymnasium's env with the same attributes, torques past the clip; each
    step from the same state (gymnasium computes the torque's terms in float32, so the two part by 1e-9 a step)."""
    import gymnasium as gym

    env = gym.make("Pendulum-v1").unwrapped
    env.reset(seed=3)
    for k, v in sets.items():
        setattr(env, k, v)
    fp = P.PendulumParams(**sets).as_array()
    rng = np.random.default_rng(0)
    s, out = env.state.copy(), np.empty(2)
    for _ in range(200):
        u = rng.uniform(-3.0, 3.0, 1)
        env.state = s.copy()
        _, r, _, _, _ = env.step(u.astype(np.float32))
        reward = P.step(fp, s, u.astype(np.float32).astype(np.float64), out)
        s = out.copy()
        assert np.allclose(s, env.state, rtol=1e-6, atol=1e-6) and reward == pytest.approx(r, rel=1e-6)


def test_pendulum_params_out_of_range_are_refused_naming_the_field() -> None:
    with pytest.raises(ParamError, match="m"):
        P.PendulumParams(m=0.0)
    with pytest.raises(ParamError, match="depth"):
        ContinuousConfig(depth=0)


def _critic(policy, obs: np.ndarray, action: np.ndarray) -> float:
    squashed = 2.0 * (action - policy.low) / (policy.high - policy.low) - 1.0
    return float(forward(_unpack(*policy.critic), np.concatenate([obs, squashed]))[0])


def test_a_candidate_is_its_reward_then_the_stale_policy_bootstrapped_by_the_critic(policy) -> None:
    """Ḡ(s, a) = r(s, a) + γ r(s₁, π(s₁)) + γ² Q(s₂, π(s₂)) at depth 2, and Q_stale(s, a) the critic, as numpy computes
    them from the exported networks."""
    fp = P.PendulumParams(m=1.3).as_array()
    s = np.array([2.5, -0.4])
    cands = np.array([[-2.0], [0.3], [1.7]])
    g, q = np.empty(3), np.empty(3)
    candidate_values(P.step, P.observe, P.terminal, fp, s, cands, 2, True, policy.gamma, *policy.actor, *policy.critic,
                     policy.low, policy.high, g, q)
    obs = np.empty(3)
    for k, a in enumerate(cands):
        P.observe(s, obs)
        assert q[k] == pytest.approx(_critic(policy, obs.copy(), a), rel=1e-9)
        s1 = np.empty(2)
        r0 = P.step(fp, s, a, s1)
        P.observe(s1, obs)
        a1 = policy.mean_action(obs.copy())
        s2 = np.empty(2)
        r1 = P.step(fp, s1, a1, s2)
        P.observe(s2, obs)
        want = r0 + policy.gamma * r1 + policy.gamma**2 * _critic(policy, obs.copy(), policy.mean_action(obs.copy()))
        assert g[k] == pytest.approx(want, rel=1e-9)


def test_the_candidates_are_the_same_however_they_are_batched(policy) -> None:
    obs = np.array([0.2, -0.9, 1.5])
    whole = Candidates(policy, obs, seed=4).next(9)
    pool = Candidates(policy, obs, seed=4)
    parts = np.concatenate([pool.next(2), pool.next(4), pool.next(3)])
    assert np.array_equal(whole, parts)
    assert np.allclose(whole[0], policy.mean_action(obs))
    assert np.all(whole >= policy.low) and np.all(whole <= policy.high)


def _search(**sets: float) -> ContinuousSearch:
    params = P.PendulumParams(**sets)
    return ContinuousSearch(BoxModel(P.DYNAMICS, params, params.as_array()))


def test_alpha_one_is_the_stale_policy_and_more_budget_never_lowers_the_mix(policy) -> None:
    s = np.array([3.0, 0.1])
    obs = np.empty(3)
    P.observe(s, obs)
    one = ContinuousPAMCTS(_search(l=1.5), policy, 1.0).decide(s, 0, Budget(iterations=100), seed=0)
    assert np.array_equal(one.action, policy.mean_action(obs)) and one.model_steps == 0
    agent = ContinuousPAMCTS(_search(l=1.5), policy, 0.5)
    best = [agent.decide(s, 0, Budget(iterations=n), seed=7) for n in (10, 100, 1000)]
    mixed = [float(np.max(0.5 * d.q + 0.5 * d.g)) for d in best]
    assert mixed[0] <= mixed[1] <= mixed[2]
    assert np.array_equal(best[2].candidates[:100], best[1].candidates)
    timed = agent.decide(s, 0, Budget(ms=5.0), seed=7)
    assert len(timed.candidates) >= 1 and timed.model_steps == len(timed.candidates) * agent.search.config.depth


def test_a_rollout_that_ends_the_episode_is_not_bootstrapped(policy) -> None:
    """A model whose every step ends the episode: Ḡ is the candidate's reward alone, one model step each."""
    from numba import njit

    @njit
    def always(fp, s):  # pragma: no cover (compiled)
        return True

    g, q = np.empty(2), np.empty(2)
    fp, s = P.PendulumParams().as_array(), np.array([1.0, 0.5])
    steps = candidate_values(P.step, P.observe, always, fp, s, np.array([[0.5], [-1.0]]), 5, True, policy.gamma,
                             *policy.actor, *policy.critic, policy.low, policy.high, g, q)
    out = np.empty(2)
    assert steps == 2 and g[1] == P.step(fp, s, np.array([-1.0]), out)


def test_a_policy_saved_and_loaded_acts_the_same(policy, tmp_path) -> None:
    back = load_policy(save_policy(policy, tmp_path / "p.npz"))
    obs = np.array([0.6, 0.8, -2.0])
    assert np.array_equal(back.mean_action(obs), policy.mean_action(obs))
    assert np.array_equal(back.critic[0], policy.critic[0]) and back.gamma == policy.gamma
    with pytest.raises(ParamError, match="path"):
        load_policy(tmp_path / "missing.zip")


@pytest.mark.slow  # trains a few hundred SAC steps (seconds)
def test_an_sb3_checkpoint_is_exported_as_sb3_acts(tmp_path) -> None:
    """A SAC that Stable-Baselines3 saved: the exported mean action is SB3's deterministic one, the exported critic
    its first Q network on the squashed action."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    from agent.policies.sb3 import load_sac

    model = SAC("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [16, 16]}, learning_starts=100,
                seed=0, device="cpu")
    model.learn(total_timesteps=300)
    model.save(tmp_path / "sac")
    policy = load_sac(tmp_path / "sac.zip")
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
        want, _ = model.predict(obs, deterministic=True)
        assert np.allclose(policy.mean_action(obs.astype(np.float64)), want, atol=1e-5)
        a = rng.uniform(-2.0, 2.0, 1)
        with torch.no_grad():
            squashed = torch.as_tensor(model.policy.scale_action(a)[None], dtype=torch.float32)
            q = model.policy.critic(torch.as_tensor(obs[None]), squashed)[0].item()
        assert _critic(policy, obs.astype(np.float64), a) == pytest.approx(q, abs=1e-4)


def test_train_sac_refuses_an_attribute_the_env_does_not_have(tmp_path) -> None:
    from agent.policies.sb3 import train_sac

    with pytest.raises(ParamError, match="attr"):
        train_sac("Pendulum-v1", 10, 0, tmp_path / "p", attrs={"mass": 2.0})
