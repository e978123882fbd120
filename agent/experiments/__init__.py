"""Experiments on top of the planner: evaluate, bench, demo."""
