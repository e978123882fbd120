"""The figures: reward against iterations and the α heat maps."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agent.envs import get as get_env
from agent.experiments.grid import SETTINGS, Cell
from agent.experiments.reproduce_report.common import optimum
from agent.experiments.reproduce_report.table1 import _stat, _table_pamcts


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _figures(out: Path, cells: list[Cell], results: dict, sweep_of: Callable) -> list[Path]:
    """Reward vs iterations per α for each setting, and the α heat-map (setting x iterations)."""
    plt = _plt()
    files = []
    by_env: dict[str, list[Cell]] = defaultdict(list)
    for c in cells:
        if c.kind == "eval" and "fig" in c.tags:
            by_env[c.spec.env].append(c)
    for env, fc in by_env.items():
        labels = [lab for lab in SETTINGS[env] if any(c.label == lab for c in fc)]
        its = sorted({c.spec.iterations for c in fc if c.spec.iterations})
        alphas = sorted({c.spec.effective_alpha for c in fc if not c.auto and c.spec.method != "dqn"})
        ncol = min(4, len(labels))
        nrow = -(-len(labels) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        best = np.full((len(labels), len(its)), np.nan)
        for k, lab in enumerate(labels):
            ax = axes[k // ncol][k % ncol]
            cand: dict[int, dict[float, float]] = defaultdict(dict)
            for a in alphas:
                pts = []
                for it in its:
                    c = next((c for c in fc if c.label == lab and not c.auto and c.spec.iterations == it
                              and c.spec.effective_alpha == a and c.spec.method != "dqn"), None)
                    st = _stat(c, results)
                    if st:
                        pts.append((it, st[0], st[1]))
                        cand[it][a] = st[0]
                if pts:
                    x, y, e = zip(*pts, strict=True)
                    ax.errorbar(x, y, yerr=e, marker="o", ms=3, capsize=2, label=f"α={a:g}" if a else "MCTS (α=0)")
            d = next((c for c in fc if c.label == lab and c.spec.method == "dqn"), None)
            st = _stat(d, results)
            if st:
                ax.axhline(st[0], color="k", ls="--", lw=1, label="DDQN (α=1)")
                for it in its:
                    cand[it][1.0] = st[0]
            pts = []
            for it in its:
                c = next((c for c in fc if c.label == lab and c.auto and c.spec.iterations == it), None)
                st = _stat(c, results)
                if st:
                    pts.append((it, st[0]))
            if pts:
                x, y = zip(*pts, strict=True)
                ax.plot(x, y, "k-", marker="*", ms=7, lw=1.5, label="PA-MCTS, α-selection")
            if get_env(env).tabular:
                ax.axhline(optimum(env, SETTINGS[env][lab]), color="g", ls=":", lw=1, label="optimum")
            ax.set_xscale("log")
            ax.set_title(f"{env} {lab}", fontsize=9)
            ax.set_xlabel("iterations per decision")
            ax.set_ylabel("return")
            for j, it in enumerate(its):
                if cand[it]:
                    best[k, j] = max(cand[it], key=lambda a, it=it: (cand[it][a], a))
        for k in range(len(labels), nrow * ncol):
            axes[k // ncol][k % ncol].axis("off")
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        files.append(_save(fig, out / "figures" / f"reward_vs_iterations_{env}.png"))
        # The α heat-map: the best α of the figure grid per (setting, iterations), and the sweep's choice.
        sweep_alpha, sweep_its = [], set()
        for lab in labels:
            t = _table_pamcts(cells, env, lab)
            sweep_alpha.append(float(sweep_of(t)["alpha"]) if t else np.nan)
            if t:
                sweep_its.add(int(sweep_of(t)["iterations"]))
        grid = np.column_stack([best, np.asarray(sweep_alpha)])
        fig, ax = plt.subplots(figsize=(1.2 * (len(its) + 1) + 2, 0.45 * len(labels) + 1.5))
        im = ax.imshow(grid, cmap="viridis", vmin=0, vmax=1, aspect="auto")
        sweep_label = "sweep (" + "/".join(str(i) for i in sorted(sweep_its)) + " it)"
        ax.set_xticks(range(len(its) + 1), [str(i) for i in its] + [sweep_label])
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel("iterations per decision")
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, f"{v:g}", ha="center", va="center", color="w" if v < 0.6 else "k", fontsize=8)
        fig.colorbar(im, ax=ax, label="best α")
        ax.set_title(f"{env}: best α per setting and budget")
        fig.tight_layout()
        files.append(_save(fig, out / "figures" / f"alpha_heatmap_{env}.png"))
    return files


__all__ = []
