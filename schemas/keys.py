"""Zenoh key expressions of one run (documented in the README)."""

from __future__ import annotations

NODES = ("simulator", "detector", "agent")


def state(run: str) -> str:
    return f"pamcts/{run}/sim/state"


def true_params(run: str) -> str:
    return f"pamcts/{run}/sim/params"


def estimate(run: str) -> str:
    return f"pamcts/{run}/detector/estimate"


def decision(run: str) -> str:
    return f"pamcts/{run}/agent/decision"


def alpha(run: str) -> str:
    return f"pamcts/{run}/agent/alpha"


def change(run: str) -> str:
    return f"pamcts/{run}/control/change"


def alive(run: str, node: str) -> str:
    return f"pamcts/{run}/alive/{node}"


def status(run: str, node: str) -> str:
    return f"pamcts/{run}/{node}/status"
