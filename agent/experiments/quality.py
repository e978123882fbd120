"""The generated quality suite: problems drawn from a seed, each method's return against the exact optimum.

Every seed is a fresh held-out set (nothing is tuned on it): gymnasium's 4x4 and 8x8 FrozenLake maps and
random maps (gymnasium's ``generate_random_map``, sizes 4-12; with ``large``, also 16x16 and 32x32) at
every slip p of :data:`LAKE_P` and step limit of :data:`LAKE_LIMITS`, and the Cliff at the sizes of
:data:`CLIFF_SIZES` and slips of :data:`CLIFF_P`. Each cell is played by the methods of :data:`METHODS`
(``pamcts evaluate`` with no flag; ``--alpha auto``; ``--paper``; α = 0; α = 1) and compared with the
exact finite-horizon optimum of the cell's own step limit. ``benchmarks/quality.py`` runs it and writes
``results/quality.md``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

LAKE_P = ("1/3", "0.5", "0.6", "0.7", "0.8", "0.9", "1")
LAKE_LIMITS = (100, 200)
CLIFF_SIZES = ((4, 12), (5, 10), (6, 16), (8, 20))
CLIFF_P = ("0", "0.1", "0.2", "0.3", "0.4")
LARGE = ((16, 400), (32, 400))  # (size, step limit) of the large random maps
#: Each method's EvalSpec options over the cell's: what the user would type.
METHODS: dict[str, dict[str, Any]] = {
    "default": {},  # pamcts evaluate, no flag: PA-MCTS with the preset "best" and its α (or its sweep)
    "auto": {"alpha": "auto"},  # --alpha auto: α swept on the cell first
    "paper": {"preset": "paper"},  # --paper: the paper's algorithm, α swept its way
    "alpha0": {"method": "mcts"},  # the default search alone
    "alpha1": {"method": "dqn"},  # the stale Q alone
    "auto-ties-best": {"alpha": "auto", "sweep": {"ties": "best"}},  # the sweep's tie to the best mean, larger α
}


@dataclass(frozen=True)
class QualityCell:
    """One problem of the suite: an environment, its ``--set`` strings and the run's step limit."""

    env: str
    sets: dict[str, str]
    max_steps: int | None
    label: str  # the map: "4x4", "8x8", "random 7x7", "cliff 5x10"
    cells: int  # the map's number of cells (the figure's order)
    p: float

    @property
    def name(self) -> str:
        limit = "" if self.max_steps is None else f", {self.max_steps} steps"
        return f"{self.label}, p = {self.sets['p']}{limit}"


def _lake_cells(label: str, desc: Sequence[str], limits: Iterable[int]) -> list[QualityCell]:
    text = "/".join(desc)
    return [QualityCell("frozenlake", {"map": text, "p": p}, limit, label, len(desc) * len(desc[0]), _number(p))
            for p in LAKE_P for limit in limits]


def _number(text: str) -> float:
    from agent.models.base import parse_number

    return float(parse_number(text))


def suite(seed: int, random_maps: int = 4, large: bool = False) -> list[QualityCell]:
    """The suite of ``seed``: the same cells for the same seed, other maps for another."""
    from gymnasium.envs.toy_text.frozen_lake import generate_random_map

    from agent.envs.builtin import NAMED_MAPS

    rng = np.random.default_rng(seed)
    cells = _lake_cells("4x4", NAMED_MAPS["4x4"], LAKE_LIMITS) + _lake_cells("8x8", NAMED_MAPS["8x8"], LAKE_LIMITS)
    for _ in range(random_maps):
        n = int(rng.integers(4, 13))
        desc = generate_random_map(n, seed=int(rng.integers(2**31)))
        cells += _lake_cells(f"random {n}x{n}", desc, LAKE_LIMITS)
    for rows, cols in CLIFF_SIZES:
        cells += [QualityCell("cliffwalking", {"rows": str(rows), "cols": str(cols), "p": p}, None,
                              f"cliff {rows}x{cols}", rows * cols, _number(p)) for p in CLIFF_P]
    if large:
        for n, limit in LARGE:
            desc = generate_random_map(n, seed=int(rng.integers(2**31)))
            cells += [c for c in _lake_cells(f"random {n}x{n}", desc, (limit,)) if c.sets["p"] in ("1/3", "0.8")]
    return cells


@dataclass(frozen=True)
class QualityTask:
    """One cell to run: its methods at ``iterations`` a decision, ``episodes`` each, and the budget checks."""

    cell: QualityCell
    methods: tuple[str, ...] = tuple(METHODS)
    iterations: int = 100
    episodes: int = 100
    seed: int = 0
    budgets: tuple[str, ...] = ()  # "10x": the default at 10x the iterations; "20ms": under a 20 ms budget, no cap
    extra: dict[str, Any] = field(default_factory=dict)  # EvalSpec options for every method (e.g. a leaf to compare)


def run_task(task: QualityTask) -> dict[str, Any]:
    """Play the cell with every method of the task; ratios to the exact optimum of the cell's step limit."""
    from agent.experiments.evaluate import EvalSpec, evaluate

    logging.getLogger("pamcts.stale").setLevel(logging.ERROR)  # "the shipped DQN does not fit this map", per run
    cell = task.cell
    base = dict(env=cell.env, sets=cell.sets, max_steps=cell.max_steps, episodes=task.episodes, seed=task.seed,
                **task.extra)
    runs = {name: {**METHODS[name], "iterations": task.iterations} for name in task.methods}
    if "10x" in task.budgets:
        runs["default 10x"] = {"iterations": 10 * task.iterations}
    if "20ms" in task.budgets:
        runs["default 20ms"] = {"budget_ms": 20.0, "iteration_cap": 0}
    out: dict[str, Any] = {"cell": asdict(cell), "name": cell.name, "methods": {}}
    for name, options in runs.items():
        r = evaluate(EvalSpec(**base, **options), workers=1, progress=False)
        out["optimum"] = r["optimal_value"]
        sweep = r.get("alpha_selection") or {}
        out["methods"][name] = {"mean": r["mean_return"], "stderr": r["stderr"], "alpha": r["alpha"],
                                "tie": sweep.get("tie"), "sweep_s": sweep.get("wall_s"),
                                "decision_ms": r["mean_decision_ms"], "iterations": r["mean_iterations"]}
    return out


def ratio(row: dict[str, Any], method: str) -> float:
    """The method's mean return over the optimum (NaN where the optimum is 0: nothing can be won)."""
    opt = row["optimum"]
    return row["methods"][method]["mean"] / opt if opt > 1e-12 else math.nan


def summary(rows: list[dict[str, Any]], method: str) -> dict[str, Any]:
    """min / 10th percentile / median of the method's ratio over the cells with an optimum above 0."""
    r = np.array([ratio(row, method) for row in rows if method in row["methods"]])
    r = r[~np.isnan(r)]
    if r.size == 0:
        return {"cells": 0}
    return {"cells": int(r.size), "min": float(r.min()), "p10": float(np.percentile(r, 10)),
            "median": float(np.median(r)), "at_least_95": int((r >= 0.95).sum())}


def budget_holds(row: dict[str, Any], method: str, z: float = 2.0) -> bool | None:
    """Whether ``method`` (a larger budget) is at least the 100-iteration default within ``z`` s.e."""
    if method not in row["methods"]:
        return None
    a, b = row["methods"]["default"], row["methods"][method]
    return b["mean"] >= a["mean"] - z * math.hypot(a["stderr"], b["stderr"])


__all__ = ["CLIFF_P", "CLIFF_SIZES", "LAKE_LIMITS", "LAKE_P", "METHODS", "QualityCell", "QualityTask",
           "budget_holds", "ratio", "run_task", "summary", "suite"]
