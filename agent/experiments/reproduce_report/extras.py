"""The runtime table and the noisy-model table."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from agent.experiments.grid import PAPER_RUNTIME, SETTINGS, Cell
from agent.experiments.reproduce_report.common import METHOD_NAMES, _fmt
from agent.experiments.reproduce_report.figures import _plt, _save
from agent.experiments.reproduce_report.table1 import _table_pamcts
from agent.experiments.stats import mean_se, rows_of


def _runtime(out: Path, cells: list[Cell], results: dict, sweep_of: Callable) -> Path:
    """``runtime.md``: PA-MCTS with α-selection per iteration count vs fine-tuning the stale DDQN."""
    lines = ["# Runtime: PA-MCTS with α-selection vs re-training the stale DDQN", "",
             "PA-MCTS time = the α sweep (one core) + one episode at the given "
             "iteration count (mean over the evaluated episodes, one core). Re-training = fine-tuning the "
             "shipped DDQN on the changed environment until its greedy return reaches the PA-MCTS return of "
             "Table 1 (or the cap). The paper's numbers are whole runs on 32–96 cores.", ""]
    for c in cells:
        if c.kind != "finetune":
            continue
        env, lab = c.spec.env, c.label
        sw = sweep_of(_table_pamcts(cells, env, lab))
        lines += [f"## {env} {lab}", "", "| method | iterations | ours (s) | paper (s) |", "|---|---|---|---|"]
        rows = []
        for e in cells:
            if (e.kind == "eval" and e.auto and e.spec.env == env and e.label == lab and e.spec.iterations
                    and e.spec.rollout == "uniform" and e.spec.backup == "mean" and e.sweep == _table_pamcts(
                        cells, env, lab).sweep):
                eps = rows_of(e, results)
                if eps:
                    rows.append((e.spec.iterations, sw["wall_s"] + float(np.mean([r["wall_s"] for r in eps])),
                                 float(np.mean([r["mean_decision_ms"] for r in eps]))))
        for it, s, ms in sorted(set(rows)):
            paper = PAPER_RUNTIME.get(env, {}).get(str(it))
            lines.append(f"| PA-MCTS (α-selection {sw['wall_s']:.2f} s + episode; {ms:.2f} ms/decision) | {it} "
                         f"| {s:.2f} | {paper if paper is not None else '—'} |")
        ft = results[c.id][0]["finetune"]
        reached = "reached" if ft["reached"] else f"not reached within the {ft['cap_s']:.0f} s cap"
        best = ft["best_eval"]["mean"] if ft["best_eval"] else float("nan")
        lines.append(f"| Re-train DDQN (fine-tune; target {ft['target']:.4g} {reached}, best {best:.4g} over "
                     f"{ft['eval_episodes']} ep) | {ft['steps']} steps | {ft['wall_s']:.1f} | "
                     f"{PAPER_RUNTIME.get(env, {}).get('Re-train DDQN', '—')} |")
        lines.append("")
    path = out / "runtime.md"
    path.write_text("\n".join(lines))
    return path


def _noisy(out: Path, cells: list[Cell], results: dict) -> list[Path]:
    noisy = [c for c in cells if c.kind == "noisy"]
    if not noisy:
        return []
    methods = ["pamcts", "alphazero", "mcts", "dqn"]
    labels = sorted({c.label for c in noisy}, key=list(SETTINGS["cartpole"]).index)
    sigmas = sorted({c.sigma for c in noisy})
    table: dict[tuple[str, float, str], tuple[float, float]] = {}
    for c in noisy:
        rows = rows_of(c, results)
        if rows:
            table[(c.label, c.sigma, c.spec.method)] = mean_se([r["return"] for r in rows])
    it = next(c.spec.iterations for c in noisy if c.spec.method == "mcts")
    lines = ["# Noisy model (CartPole): perceived gravity = true + N(0, σ) per episode", "",
             f"Search methods plan with the perceived gravity ({it} iterations per decision; PA-MCTS picks α by a "
             "sweep on the perceived model); the world keeps the true one. DDQN does not use the model.", "",
             "| setting | σ | " + " | ".join(METHOD_NAMES[m] for m in methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    for lab in labels:
        for s in sigmas:
            cellsx = [table.get((lab, s, m)) for m in methods]
            lines.append(f"| {lab} | {s:g} | " + " | ".join(_fmt(*x, "cartpole") if x else "—" for x in cellsx)
                         + " |")
    path = out / "noisy.md"
    path.write_text("\n".join(lines) + "\n")
    files = [path]
    plt = _plt()
    fig, axes = plt.subplots(1, len(labels), figsize=(5 * len(labels), 3.6), squeeze=False)
    for ax, lab in zip(axes[0], labels, strict=True):
        x = np.arange(len(sigmas))
        w = 0.8 / len(methods)
        for k, m in enumerate(methods):
            vals = [table.get((lab, s, m), (np.nan, 0.0)) for s in sigmas]
            ax.bar(x + k * w, [v[0] for v in vals], w, yerr=[v[1] for v in vals], label=METHOD_NAMES[m])
        ax.set_xticks(x + 0.4 - w / 2, [f"σ={s:g}" for s in sigmas])
        ax.set_title(f"CartPole {lab}")
        ax.set_ylabel("return")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    files.append(_save(fig, out / "figures" / "noisy_model.png"))
    return files


__all__ = []
