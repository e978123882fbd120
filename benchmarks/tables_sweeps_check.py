"""Re-run every α sweep scored on the tables that ``results/`` stores, and compare with the stored one.

Run from the repository root: ``.venv/bin/python benchmarks/tables_sweeps_check.py [--results results]``.
For each sweep cell of the full grid with ``score="tables"`` whose result is stored under
``results/cells/``, the sweep is run again exactly as ``pamcts reproduce`` runs it and its chosen α,
scores and standard errors are compared with the stored ones (to 1e-12). Prints one line a sweep
and exits 1 if any differs: the check that a change of code left the stored results as they are.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agent.experiments.grid import build_cells
from agent.experiments.reproduce import _sweep


def _same(a: dict, b: dict) -> bool:
    keys = ("scores", "stderr")
    return a["alpha"] == b["alpha"] and all(
        set(a[k]) == set(b[k]) and all(abs(a[k][x] - b[k][x]) <= 1e-12 for x in a[k]) for k in keys)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results", help="the results folder (default results/)")
    args = ap.parse_args()
    cells = [c for c in build_cells(("frozenlake", "cliffwalking"), quick=False)
             if c.kind == "sweep" and c.sweep is not None and c.sweep.score == "tables"]
    checked = differ = 0
    for cell in cells:
        path = Path(args.results) / "cells" / f"{cell.id}-0.json"
        if not path.is_file():
            continue
        stored = json.loads(path.read_text())["result"]["sweep"]
        again = _sweep(cell.spec, cell.sweep)
        ok = _same(stored, again)
        checked += 1
        differ += not ok
        print(f"{'same' if ok else 'DIFFERS'}  {cell.spec.env} {cell.label} it={cell.sweep.iterations}: "
              f"α {stored['alpha']} -> {again['alpha']}")
    print(f"{checked} stored tables sweeps re-run, {differ} differ")
    return 1 if differ or not checked else 0


if __name__ == "__main__":
    sys.exit(main())
