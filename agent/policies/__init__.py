"""Policies and Q sources: the stale Q (DDQN or value iteration), AlphaZero, the exact optimum (tabular)."""
