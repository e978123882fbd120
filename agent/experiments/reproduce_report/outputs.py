"""write_outputs: every output file of a reproduce run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from agent.experiments.grid import Cell
from agent.experiments.reproduce_report.common import _episodes_csv, _sweeps_csv
from agent.experiments.reproduce_report.extras import _noisy, _runtime
from agent.experiments.reproduce_report.figures import _figures
from agent.experiments.reproduce_report.table1 import _table1


def write_outputs(out: Path, cells: list[Cell], results: dict[str, dict[int, dict]], summary: dict,
                  sweep_of: Callable[[Cell], dict]) -> list[str]:
    """Write every output file of a run under ``out``; returns their paths."""
    files = [_episodes_csv(out, cells, results, sweep_of), _sweeps_csv(out, cells, results)]
    tables = _table1(out, cells, results, sweep_of, summary)
    files.append(tables)
    files.append(_runtime(out, cells, results, sweep_of))
    noisy = _noisy(out, cells, results)
    if noisy:
        files.extend(noisy)
    files.extend(_figures(out, cells, results, sweep_of))
    return [str(f) for f in files if f]


__all__ = ["write_outputs"]
