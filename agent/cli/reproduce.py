"""``pamcts reproduce``: the paper's Table 1, figures, runtime table and noisy-model experiment."""

from __future__ import annotations

import argparse
import json
from typing import Any

from agent.models import ParamError


def add_parser(sub: Any) -> None:
    """The ``reproduce`` command."""
    rp = sub.add_parser("reproduce", help="the paper's Table 1, figures, runtime table and noisy-model experiment")
    rp.add_argument("--out", default="results", help="output folder (default results/); finished cells are kept")
    rp.add_argument("--quick", action="store_true", help="a minutes-long subset with the same code paths")
    rp.add_argument("--only", action="append", metavar="ENV",
                    help="only this environment of the paper's grid (repeatable)")
    rp.add_argument("--workers", type=int, help="worker processes / Ray CPUs (default: all cores)")
    rp.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray tasks (pip install -e '.[ray]')")
    rp.add_argument("--address", help="Ray cluster address (default: start a local one)")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    rp.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run the grid's cells not finished yet; list the outputs."""
    from agent.experiments.reproduce import reproduce

    if args.workers is not None and args.workers < 1:
        raise ParamError("workers", f"{args.workers!r} is outside the accepted range [1, inf)")
    res = reproduce(args.out, quick=args.quick, only=args.only, workers=args.workers, backend=args.backend,
                    address=args.address, progress=not args.no_progress, seed=args.seed)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['cells']} cells, {res['run']} chunks run, {res['skipped']} resumed, "
              f"{res['wall_s']:.0f} s; outputs in {res['out']}:")
        for f in res.get("files", []):
            print(f"  {f}")
    return 0
