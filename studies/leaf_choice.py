"""How the tabular default's search was chosen: each candidate's exact value on generated training cells.

    .venv/bin/python studies/leaf_choice.py --seed 11 [--iterations 25,100] [--out results/leaf_choice.json]

For every cell of the suite (agent.experiments.quality, seed ``--seed``, two random maps) and every candidate
search, one fresh search is run at every (cell, step) of the problem with a seed of its own, and the policy
those searches make PA-MCTS follow is evaluated *exactly*, by backward induction over the steps on the
model's tables, for α = 0, 0.25, 0.5, 0.75 and 1 at once (the search does not depend on α). No episode is
played, so the numbers carry no outcome noise: only the searches' seeds. The ratio to the exact optimum is
printed per candidate (min / 10th percentile / median over the cells). The chosen default was measured
here on seed 11 and checked with played episodes on another seed (benchmarks/quality.py, docs/defaults.md).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from agent.envs import get
from agent.experiments.backends import make_backend
from agent.experiments.quality import suite
from agent.models.tabular import TabularState
from agent.pamcts import choose, mix
from agent.policies.optimal import TabularQ
from agent.policies.stale import stale_q
from agent.search.dp import BellmanSearch
from agent.search.types import Budget, SearchConfig
from agent.seeding import seed_words

ALPHAS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: (name, search γ, leaf, leaf γ): the previous default, γ = 1 with the bound, and the discounted leaves.
CANDIDATES = (("bound, γ 0.99", 0.99, "bound", 0.99), ("bound, γ 1", 1.0, "bound", 0.99),
              ("discounted 0.95, γ 1", 1.0, "discounted", 0.95), ("discounted 0.99, γ 1", 1.0, "discounted", 0.99),
              ("discounted 0.995, γ 1", 1.0, "discounted", 0.995), ("discounted 0.999, γ 1", 1.0, "discounted", 0.999),
              ("discounted 1, γ 1", 1.0, "discounted", 1.0),
              ("discounted 0.99999, γ 0.99999", 0.99999, "discounted", 0.99999))
#: The p values of the training cells (``--all-p``: every p of the suite).
TRAINING_P = ("1/3", "0.8", "0.1", "0.3")


def exact_values(task: dict[str, Any]) -> dict[str, Any]:
    """The exact value, from the start, of the fresh-search PA-MCTS policy of one candidate for every α."""
    spec = get(task["env"])
    params = spec.make_params(task["sets"])
    model = spec.make_model(params, task["max_steps"])
    tb, steps = model.tables, model.max_steps
    q = stale_q(spec.name, "stale-vi", None, params)
    _, gamma, leaf, leaf_gamma = task["candidate"]
    search = BellmanSearch(model, SearchConfig(c=0.1, gamma=gamma), leaf=leaf, leaf_gamma=leaf_gamma)
    live = [c for c in range(tb.n_cells) if not tb.done[c].all()]
    v = np.zeros((len(ALPHAS), tb.n_cells))
    cont = ~tb.done
    for t in range(steps - 1, -1, -1):
        r = tb.rbase + tb.rstep * (t + 1)
        q_next = np.einsum("cak,icak->ica", tb.probs, r[None] + cont[None] * v[:, tb.nxt])
        new = np.zeros_like(v)
        for c in live:
            g = search.search(TabularState(c, t), t, Budget(iterations=task["iterations"]),
                              seed=seed_words(task["seed"], c, t)).values
            qs = np.asarray(q(TabularState(c, t)))
            for i, a in enumerate(ALPHAS):
                new[i, c] = q_next[i, c, int(choose(mix(qs if a > 0 else None, g, a), qs if a > 0 else None))]
        v = new
    opt = TabularQ(model, gamma=1.0).value(model.initial(None))
    return {**task, "optimum": opt, "values": v[:, tb.start].tolist()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--iterations", default="100")
    ap.add_argument("--random-maps", type=int, default=2)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="results/leaf_choice.json")
    ap.add_argument("--candidates", help="candidate names separated by | (default: all): "
                                         + "; ".join(c[0] for c in CANDIDATES))
    ap.add_argument("--all-p", action="store_true", help=f"every p of the suite (default: {', '.join(TRAINING_P)})")
    ap.add_argument("--large", action="store_true", help="also the suite's 16x16 and 32x32 maps")
    ap.add_argument("--only", help="only cells whose name starts with this text (alternatives separated by |)")
    args = ap.parse_args()
    cells = [c for c in suite(args.seed, args.random_maps, args.large) if args.all_p or c.sets["p"] in TRAINING_P]
    if args.only:
        cells = [c for c in cells if c.name.startswith(tuple(args.only.split("|")))]
    names = [n.strip() for n in args.candidates.split("|")] if args.candidates else [c[0] for c in CANDIDATES]
    unknown = set(names) - {c[0] for c in CANDIDATES}
    if unknown:
        raise SystemExit(f"--candidates: unknown {sorted(unknown)}; accepted: {[c[0] for c in CANDIDATES]}")
    candidates = [c for c in CANDIDATES if c[0] in names]
    tasks = [{"env": c.env, "sets": c.sets, "max_steps": c.max_steps, "name": c.name, "candidate": list(cand),
              "iterations": int(it), "seed": args.seed}
             for c in cells for cand in candidates for it in args.iterations.split(",")]
    rows = []
    be = make_backend("local", max(1, args.workers))
    try:
        for _, row in be.map_unordered(exact_values, tasks):
            rows.append(row)
    finally:
        be.close()
    print(f"{len(cells)} cells of seed {args.seed}; ratio to the optimum, min / 10th pct / median, per α {ALPHAS}")
    for cand in candidates:
        for it in args.iterations.split(","):
            sel = [r for r in rows if r["candidate"][0] == cand[0] and r["iterations"] == int(it)
                   and r["optimum"] > 1e-12]
            ratios = np.array([[v / r["optimum"] for v in r["values"]] for r in sel])
            cols = "  ".join(f"{ratios[:, i].min():.2f}/{np.percentile(ratios[:, i], 10):.2f}/"
                             f"{np.median(ratios[:, i]):.2f}" for i in range(len(ALPHAS)))
            print(f"{cand[0]:>22}, {it:>4} it: {cols}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"seed": args.seed, "alphas": ALPHAS, "args": vars(args), "rows": rows},
                                         indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
