"""A hand-written competition ``submission.py``: the AAMAS 2026 template calls ``get_agent(env_id)``.

Where the template's ``AAMAS_Comp`` is importable the agent is its ``ModelBasedAgent``, so its evaluator calls
``validate_and_get_action(obs, planning_env)``. This file covers the ids we plan on (FrozenLake-v1, CartPole-v1,
…) but not the template's Ant-v5: ``pamcts nsgym submission --template DIR`` writes the complete entry
(docs/nsgym.md, "In the competition").

    python examples/nsgym_submission.py      # plays one episode of the FrozenLake example, fully notified
"""

from __future__ import annotations

from agent.nsgym import get_agent as pamcts_agent


def get_agent(env_id: str):
    """Our PA-MCTS agent for ``env_id`` (``"FrozenLake-v1"``, ``"CartPole-v1"``), 20 ms a decision."""
    return pamcts_agent(env_id, budget_ms=20.0)


if __name__ == "__main__":
    import gymnasium as gym
    from ns_gym.schedulers import ContinuousScheduler
    from ns_gym.update_functions import DistributionDecrementUpdate
    from ns_gym.wrappers import NSFrozenLakeWrapper

    update = DistributionDecrementUpdate(ContinuousScheduler(), k=0.025)
    env = NSFrozenLakeWrapper(gym.make("FrozenLake-v1", is_slippery=False), {"P": update},
                              change_notification=True, delta_change_notification=True, initial_prob_dist=[1, 0, 0])
    agent = get_agent("FrozenLake-v1")
    obs, _ = env.reset(seed=0)
    done, total = False, 0.0
    while not done:
        obs, reward, term, trunc, _ = env.step(agent.get_action(obs, env.get_planning_env()))
        total += float(getattr(reward, "reward", reward))
        done = term or trunc
    ms = [d.decision_ms for d in agent.decisions]
    print(f"return {total}, {len(ms)} decisions, {sum(ms) / len(ms):.2f} ms a decision on average")
