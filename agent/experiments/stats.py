"""Statistics of ``pamcts reproduce``'s finished chunks, shared by the runner, the report and the
scripts under ``benchmarks/``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from agent.experiments.grid import Cell


def rows_of(cell: Cell, results: dict[str, dict[int, dict]]) -> list[dict]:
    """The episode rows of ``cell`` in episode order."""
    return [r for lo in sorted(results[cell.id]) for r in results[cell.id][lo].get("rows", [])]


def mean_se(xs: list[float]) -> tuple[float, float]:
    """The mean of ``xs`` and its standard error (0 for a single value)."""
    a = np.asarray(xs, dtype=float)
    return float(a.mean()), (float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0)


def overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Whether two (mean, s.e., ...) returns lie within one standard error: their intervals overlap."""
    return a[0] + a[1] >= b[0] - b[1]


__all__ = ["mean_se", "overlap", "rows_of"]
