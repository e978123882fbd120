"""Policies and Q sources: exact value iteration (tabular); the stale networks arrive with issue 3."""
