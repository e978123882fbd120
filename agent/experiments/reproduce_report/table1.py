"""Table 1 beside the paper's, and the selection-quality and tabular-extra sections under it."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agent.alpha import SweepConfig
from agent.envs import get as get_env
from agent.experiments.grid import PAPER, RACING_Z, SETTINGS, Cell
from agent.experiments.reproduce_report.common import _fmt, _paper_mean, optimum
from agent.experiments.stats import mean_se, overlap, rows_of


def _table_pamcts(cells: list[Cell], env: str, label: str) -> Cell | None:
    """The Table 1 PA-MCTS cell (α-selection, fixed iterations) of a setting."""
    return next((c for c in cells if c.kind == "eval" and "table" in c.tags and c.spec.env == env
                 and c.label == label and c.spec.method == "pamcts" and c.auto), None)


def _stat(cell: Cell | None, results: dict, n: int | None = None) -> tuple[float, float, int] | None:
    """Mean return, its standard error and the episode count of ``cell`` (its first ``n`` episodes)."""
    if cell is None:
        return None
    rows = rows_of(cell, results)[:n]
    if not rows:
        return None
    m, se = mean_se([r["return"] for r in rows])
    return m, se, len(rows)


def _verdict(ours: dict[str, float], theirs: float) -> str:
    """A PA-MCTS cell against the paper's: met, within one standard error, or not met."""
    if ours["mean"] >= theirs:
        return "met"
    return "within 1 s.e." if ours["mean"] + ours["se"] >= theirs else "NOT met"


def _table1(out: Path, cells: list[Cell], results: dict, sweep_of: Callable, summary: dict) -> Path:
    """``table1.md``: Table 1's shape, ours beside the paper's; the target checks; tabular extras."""
    lines = ["# Table 1, reproduced", "",
             f"Run: `{summary.get('command', '')}` on {summary.get('date', '')}, {summary['workers']} workers, "
             f"backend {summary['backend']}, {summary['wall_s']:.0f} s wall for this invocation ({summary['run']} "
             f"chunks run, {summary['skipped']} resumed); {summary['compute_s']:.0f} s of worker time over all "
             "chunks.", "",
             "Mean return ± standard error. Each cell: **ours** / paper. PA-MCTS uses the α chosen by the "
             "α-selection sweep (shown in brackets).", ""]
    checks: list[str] = []
    data: dict[str, Any] = {}
    envs = sorted({c.spec.env for c in cells if c.kind == "eval"}, key=list(SETTINGS).index)
    for env in envs:
        tabular = get_env(env).tabular
        labels = [lab for lab in SETTINGS[env] if any(c.label == lab and c.spec.env == env for c in cells)]
        sample = next(c for c in cells if c.spec.env == env and c.kind == "eval" and "table" in c.tags
                      and c.spec.method == "mcts")
        wall = next(c for c in cells if c.spec.env == env and c.kind == "eval" and "wall" in c.tags)
        az = next(c for c in cells if c.spec.env == env and c.kind == "eval" and c.spec.method == "alphazero")
        n_it, ms, n_az = sample.spec.iterations, wall.spec.budget_ms, az.spec.iterations
        defaults = [c for c in cells if c.kind == "eval" and "defaults" in c.tags and c.spec.env == env]
        head = (f"| {env} | DDQN | MCTS {n_it} it | AlphaZero {n_az} it | PA-MCTS {n_it} it | MCTS {ms:g} ms "
                f"| PA-MCTS {ms:g} ms |" + (f" PA-MCTS {n_it} it, α swept at {n_it} it | MCTS {n_it} it, the paper's "
                                             f"rollouts | PA-MCTS {n_it} it, the paper's rollouts | PA-MCTS "
                                             f"{n_it} it, Bellman backups + graph reuse (the bound leaf) | optimum |"
                                             if tabular else "")
                + (f" PA-MCTS {n_it} it, our defaults: α scored by the {defaults[0].sweep.score} |"
                   if defaults else ""))
        lines += [f"## {env}", "", head, "|" + "---|" * (head.count("|") - 1)]
        for lab in labels:
            paper = PAPER[env].get(lab)
            row = [lab]
            stats: dict[str, Any] = {}
            for i, (method, tag) in enumerate((("dqn", "table"), ("mcts", "table"), ("alphazero", "table"),
                                               ("pamcts", "table"), ("mcts", "wall"), ("pamcts", "wall"))):
                c = next((c for c in cells if c.kind == "eval" and tag in c.tags and c.spec.env == env
                          and c.label == lab and c.spec.method == method and (method != "pamcts" or c.auto)
                          and c.spec.backup == "mean" and c.spec.rollout == "uniform"), None)
                st = _stat(c, results)
                if st is None:
                    row.append("—")
                    continue
                txt = _fmt(st[0], st[1], env)
                if method == "pamcts":
                    txt += f" [α={sweep_of(c)['alpha']:g}]"
                if st[2] != c.spec.episodes or (sample.spec.episodes != st[2]):
                    txt += f" ({st[2]} ep)"
                if tag == "table" and paper is not None:
                    txt = f"**{txt}** / {paper[i]}"
                row.append(txt)
                stats[f"{method}_{tag}"] = {"mean": st[0], "se": st[1], "episodes": st[2]}
            if tabular:
                m = next((c for c in cells if c.kind == "eval" and "matched" in c.tags and c.spec.env == env
                          and c.label == lab), None)
                st = _stat(m, results)
                if st is not None:
                    row.append(f"{_fmt(st[0], st[1], env)} [α={sweep_of(m)['alpha']:g}]")
                    stats["pamcts_matched"] = {"mean": st[0], "se": st[1], "episodes": st[2]}
                else:
                    row.append("—")
                for method in ("mcts", "pamcts"):  # the hand-written rollout policy of the paper's code
                    pc = next((c for c in cells if c.kind == "eval" and "paperroll" in c.tags and c.spec.env == env
                               and c.label == lab and c.spec.method == method), None)
                    st = _stat(pc, results)
                    if st is None:
                        row.append("—")
                        continue
                    txt = _fmt(st[0], st[1], env)
                    row.append(f"{txt} [α={sweep_of(pc)['alpha']:g}]" if method == "pamcts" else txt)
                    stats[f"{method}_paper_rollouts"] = {"mean": st[0], "se": st[1], "episodes": st[2],
                                                         "c": pc.spec.c}
                bt = next((c for c in cells if c.kind == "eval" and "bellmantable" in c.tags and c.spec.env == env
                           and c.label == lab), None)
                st = _stat(bt, results)
                if st is None:
                    row.append("—")
                else:
                    row.append(f"{_fmt(st[0], st[1], env)} [α={sweep_of(bt)['alpha']:g}]")
                    stats["pamcts_bellman_reuse_table"] = {"mean": st[0], "se": st[1], "episodes": st[2]}
                opt = optimum(env, SETTINGS[env][lab])
                row.append(f"{opt:.4f}")
                stats["optimum"] = opt
            if defaults:
                dc = next((c for c in defaults if c.label == lab), None)
                st = _stat(dc, results)
                row.append("—" if st is None else f"{_fmt(st[0], st[1], env)} [α={sweep_of(dc)['alpha']:g}]")
                if st is not None:
                    stats["pamcts_defaults"] = {"mean": st[0], "se": st[1], "episodes": st[2]}
            lines.append("| " + " | ".join(row) + " |")
            data.setdefault(env, {})[lab] = stats
            if paper is not None and "pamcts_table" in stats:
                ours, theirs = stats["pamcts_table"], _paper_mean(paper[3])
                verdict = _verdict(ours, theirs)
                extra = ""
                if "pamcts_matched" in stats:
                    mm = stats["pamcts_matched"]["mean"]
                    extra = f"; with α swept at the evaluated budget {mm:.4g} — {'met' if mm >= theirs else 'NOT met'}"
                if "pamcts_paper_rollouts" in stats:
                    pr = stats["pamcts_paper_rollouts"]
                    extra += (f"; with the paper's rollout policy {pr['mean']:.4g} ± {pr['se']:.2g} — "
                              f"{_verdict(pr, theirs)}")
                if "pamcts_bellman_reuse_table" in stats:
                    br = stats["pamcts_bellman_reuse_table"]
                    extra += (f"; with Bellman backups + graph reuse {br['mean']:.4g} — "
                              f"{_verdict(br, theirs)}")
                checks.append(f"- {env} {lab}: PA-MCTS {ours['mean']:.4g} ± {ours['se']:.2g} vs paper {theirs:g} "
                              f"— {verdict}{extra}")
        lines.append("")
        if tabular:
            lines += _tabular_extra(env, labels, cells, results, sweep_of, data)
    lines += ["## Target: every PA-MCTS cell ≥ the paper's", "", *checks, ""]
    lines += _selection_quality(cells, results, sweep_of, data)
    path = out / "table1.md"
    path.write_text("\n".join(lines))
    (out / "table1.json").write_text(json.dumps(data, indent=1))
    return path


def _selection_quality(cells: list[Cell], results: dict, sweep_of: Callable, data: dict) -> list[str]:
    """The chosen α's return against the best fixed α of the figure grid, per setting and budget."""
    out = ["## α-selection: the chosen α against the best fixed α", "",
           "Per setting and iteration count of the figure grid: PA-MCTS with the α the sweep chose, and the "
           "best of the fixed α (0, 0.25, 0.5, 0.75 and 1 = DDQN) on the same episodes. Besides the paper's "
           "low-iteration sweep, PA-MCTS with α swept at the evaluated budget itself: tabular with the grid's "
           "episodes per halving round and with 32; every env pruned by racing instead of halving (α dropped "
           f"only when clearly worse than the leader: paired differences more than {RACING_Z:g} s.e. below 0; "
           f"survivors double their episodes each round, up to {SweepConfig().max_episodes}); and tabular scored on "
           "the tables: no episodes, the expected return of PA-MCTS's action distribution per cell (sampled "
           "by searches shared by every α) computed exactly on the model.", "",
           "| env | setting | iterations | chosen α | its return | best fixed α | its return | within 1 s.e. | "
           "α swept at this budget | its return | within 1 s.e. | the same, 32 a round | its return | within 1 s.e. | "
           "the same, racing | its return | within 1 s.e. | the same, on the tables | its return | within 1 s.e. |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    n_ok = n_all = 0
    # [within 1 s.e., of] per column besides the paper's sweep, keyed by its cells' tag
    tally = {"figmatched": [0, 0], "figmatched32": [0, 0], "figraced": [0, 0], "figtables": [0, 0]}
    # wall time of the racing and the tables sweeps per env
    sweep_s: dict[str, dict[str, list[float]]] = {"figraced": defaultdict(list), "figtables": defaultdict(list)}
    for auto in cells:
        if not (auto.kind == "eval" and auto.auto and "fig" in auto.tags and auto.spec.backup == "mean"
                and auto.spec.rollout == "uniform"):
            continue
        env, lab, it = auto.spec.env, auto.label, auto.spec.iterations
        fixed = [c for c in cells if c.kind == "eval" and "fig" in c.tags and c.spec.env == env and c.label == lab
                 and not c.auto and (c.spec.iterations == it or c.spec.method == "dqn")]
        # Every α is judged on the same episodes: a cell that another output (Table 1) also wants has
        # more of them than the figure grid's, so all are cut to the fewest any of them has.
        n = min((len(rows_of(c, results)) for c in [auto, *fixed] if c.id in results), default=0) or None
        st = _stat(auto, results, n)
        best = None
        for c in fixed:
            sc = _stat(c, results, n)
            if sc is not None and (best is None or sc[0] > best[1][0]):
                best = (c.spec.effective_alpha, sc)
        if st is None or best is None:
            continue
        ok = overlap(st, best[1])
        n_ok += ok
        n_all += 1
        mtxt = []
        for tag, t in tally.items():
            matched = next((c for c in cells if c.kind == "eval" and c.auto and tag in c.tags
                            and c.spec.env == env and c.label == lab and c.spec.iterations == it), None)
            sm = _stat(matched, results, n)
            if sm is None:
                mtxt.append("— | — | —")
                continue
            mok = overlap(sm, best[1])
            t[0] += mok
            t[1] += 1
            if tag in sweep_s:
                sweep_s[tag][env].append(sweep_of(matched)["wall_s"])
            mtxt.append(f"{sweep_of(matched)['alpha']:g} | {_fmt(sm[0], sm[1], env)} | {'yes' if mok else 'no'}")
        out.append(f"| {env} | {lab} | {it} | {sweep_of(auto)['alpha']:g} | {_fmt(st[0], st[1], env)} | "
                   f"{best[0]:g} | {_fmt(best[1][0], best[1][1], env)} | {'yes' if ok else 'no'} | "
                   f"{' | '.join(mtxt)} |")
    data["alpha_selection_within_1se"] = {"ok": n_ok, "of": n_all}
    for tag, key in (("figmatched", "matched"), ("figmatched32", "matched32"), ("figraced", "raced"),
                     ("figtables", "tables")):
        data[f"alpha_selection_{key}_within_1se"] = {"ok": tally[tag][0], "of": tally[tag][1]}
    (m8, a8), (m32, a32), (mr, ar), (mt, at) = tally.values()
    took = {}
    for tag, per_env in sweep_s.items():
        t = "; ".join(f"{e} {min(v):.2g}–{max(v):.3g} s, median {float(np.median(v)):.3g} s"
                      for e, v in per_env.items())
        took[tag] = f" (its sweeps took {t}, with the grid's workers sharing the machine)" if t else ""
    return [*out, "", f"Within one standard error (the intervals overlap): {n_ok} of {n_all}; with α swept at the "
            f"evaluated budget (tabular): {m8} of {a8}, with 32 episodes a round {m32} of {a32}; by racing at "
            f"the evaluated budget {mr} of {ar}{took['figraced']}; scored on the tables at the evaluated budget "
            f"{mt} of {at}{took['figtables']}.", ""]


def _bell_text(runs: list[tuple[int, str, float]], it: int, opt: float) -> str:
    """``PA-MCTS / MCTS`` returns (% of the optimum) at ``it``; a budget with only one of them names it."""
    got = [(m, f"{v:.3f} ({100 * v / opt:.0f} %)") for i2, m, v in runs if i2 == it]
    if len(got) == 1:
        return f"{got[0][1]} {'PA-MCTS' if got[0][0] == 'pamcts' else 'MCTS'}"
    return " / ".join(t for _, t in got)


def _tabular_extra(env: str, labels: list[str], cells: list[Cell], results: dict, sweep_of: Callable,
                   data: dict) -> list[str]:
    """PA-MCTS (α-selection) per iteration count, as % of the exact optimum; uniform vs stale-Q rollouts."""
    its = sorted({c.spec.iterations for c in cells if c.kind == "eval" and c.spec.env == env and c.auto
                  and c.spec.iterations is not None})
    if not its:
        return []
    head = ("| setting | optimum | " + " | ".join(f"{it} it" for it in its) + " | the paper's rollouts | "
            "stale-Q rollouts | ")
    head += ("smallest budget ≥ 97 % | Bellman backups, γ = 1: PA-MCTS / MCTS | "
             "Bellman backups + graph reuse: PA-MCTS / MCTS |")
    out = [f"PA-MCTS with α-selection against the exact optimum ({env}; % of optimum). The paper's search at "
           "each iteration count (uniform rollouts); the paper's rollouts: the hand-written per-cell policy of the "
           "paper's code (`--rollout paper`); stale-Q rollouts: ε-greedy on the stale Q; Bellman backups: "
           "`--backup bellman --gamma 1`; graph reuse: `--reuse` (the search keeps its graph between the decisions of "
           "one episode) — the last three are options of this code, not of the paper's:", "", head,
           "|" + "---|" * (head.count("|") - 1)]
    for lab in labels:
        opt = optimum(env, SETTINGS[env][lab])
        row, need = [lab, f"{opt:.4f}"], "—"
        sq, pr = [], []
        bell: dict[bool, list] = {False: [], True: []}  # by graph reuse
        table_sweep = getattr(_table_pamcts(cells, env, lab), "sweep", None)  # the paper's low-iteration sweep
        for it in its:
            c = next((c for c in cells if c.kind == "eval" and c.spec.env == env and c.label == lab and c.auto
                      and c.spec.iterations == it and c.spec.rollout == "uniform" and c.spec.backup == "mean"
                      and c.sweep == table_sweep), None)
            for reuse in (False, True):
                for m in ("pamcts", "mcts"):
                    cb = next((c for c in cells if c.kind == "eval" and c.spec.env == env and c.label == lab
                               and c.spec.iterations == it and c.spec.backup == "bellman" and c.spec.method == m
                               and c.spec.reuse == reuse), None)
                    stb = _stat(cb, results)
                    if stb is not None:
                        bell[reuse].append((it, m, stb[0]))
                        key = f"{m}_bellman{'_reuse' if reuse else ''}_{it}"
                        data[env][lab][key] = {"mean": stb[0], "se": stb[1],
                                               "pct_of_optimum": 100 * stb[0] / opt if opt else None}
            st = _stat(c, results)
            if st is None:
                row.append("—")
                continue
            pct = 100 * st[0] / opt if opt > 0 else float("nan")
            row.append(f"{st[0]:.3f} ({pct:.0f} %)")
            if need == "—" and st[0] >= 0.97 * opt:
                need = f"{it} it"
            data[env][lab][f"pamcts_auto_{it}"] = {"mean": st[0], "se": st[1], "pct_of_optimum": pct}
            c2 = next((c for c in cells if c.kind == "eval" and c.spec.env == env and c.label == lab and c.auto
                       and c.spec.iterations == it and c.spec.rollout == "stale-q"), None)
            c3 = next((c for c in cells if c.kind == "eval" and c.spec.env == env and c.label == lab and c.auto
                       and c.spec.iterations == it and c.spec.rollout == "paper" and "extra" in c.tags), None)
            st3 = _stat(c3, results)
            if st3 is not None:
                pr.append(f"{it} it: {st3[0]:.3f} ({100 * st3[0] / opt:.0f} %)" if opt > 0 else f"{st3[0]:.3f}")
                data[env][lab][f"pamcts_auto_{it}_paper_rollouts"] = {"mean": st3[0], "se": st3[1]}
            st2 = _stat(c2, results)
            if st2 is not None:
                sq.append(f"{it} it: {st2[0]:.3f} ({100 * st2[0] / opt:.0f} %)" if opt > 0 else f"{st2[0]:.3f}")
                data[env][lab][f"pamcts_auto_{it}_stale_q"] = {"mean": st2[0], "se": st2[1]}
        wall = next((c for c in cells if c.kind == "eval" and "wall" in c.tags and c.spec.env == env
                     and c.label == lab and c.spec.method == "pamcts"), None)
        st = _stat(wall, results)
        if need == "—" and st is not None and st[0] >= 0.97 * opt:
            need = f"{wall.spec.budget_ms:g} ms"
        btxt = ["; ".join(f"{it} it: {_bell_text(b, it, opt)}" for it in sorted({x[0] for x in b})) or "—"
                for b in (bell[False], bell[True])]
        row += ["; ".join(pr) or "—", "; ".join(sq) or "—", need, *btxt]
        out.append("| " + " | ".join(row) + " |")
    return [*out, ""]


__all__ = []
