"""What the report's parts share: method names, formatting, the exact optimum, the α a cell ran with, and the
episode and sweep CSVs."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

from agent.envs import get as get_env
from agent.envs import make_params
from agent.experiments.evaluate import optimal_q
from agent.experiments.grid import Cell
from agent.experiments.stats import rows_of

METHOD_NAMES = {"dqn": "DDQN", "mcts": "MCTS", "alphazero": "AlphaZero", "pamcts": "PA-MCTS", "optimal": "optimum"}


def _fmt(m: float, se: float, env: str) -> str:
    digits = 3 if get_env(env).tabular else 1
    return f"{m:.{digits}f} ± {se:.{digits}f}"


def optimum(env: str, sets: dict[str, str]) -> float:
    """The exact optimal return of a tabular setting (value iteration on its true params)."""
    q = optimal_q(env, make_params(env, sets))
    return float(q.value(q.model.initial(None)))


def _paper_mean(text: str) -> float:
    return float(text.split("±")[0])


def _alpha_of(cell: Cell, sweep_of: Callable[[Cell], dict]) -> float | None:
    if cell.kind == "eval" and cell.auto:
        return float(sweep_of(cell)["alpha"])
    if cell.spec.method == "pamcts":
        return cell.spec.alpha
    return cell.spec.effective_alpha if cell.kind == "eval" else None


def _episodes_csv(out: Path, cells: list[Cell], results: dict, sweep_of: Callable) -> Path:
    path = out / "episodes.csv"
    cols = ["cell", "kind", "tags", "env", "setting", "method", "alpha", "alpha_auto", "iterations", "budget_ms",
            "rollout", "sigma", "perceived_gravity", "episode", "return", "steps", "decisions", "mean_decision_ms",
            "max_decision_ms", "deadline_misses", "search_iterations", "wall_s", "backup", "c", "gamma", "reuse"]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for c in cells:
            if c.kind not in ("eval", "noisy"):
                continue
            alpha = _alpha_of(c, sweep_of)
            for r in rows_of(c, results):
                w.writerow([c.id, c.kind, "+".join(sorted(c.tags)), c.spec.env, c.label, c.spec.method,
                            r.get("alpha", alpha), c.auto, c.spec.iterations, c.spec.budget_ms, c.spec.rollout,
                            c.sigma, r.get("perceived_gravity", ""), r["episode"], r["return"], r["steps"],
                            r["decisions"], f"{r['mean_decision_ms']:.4f}", f"{r['max_decision_ms']:.4f}",
                            r["deadline_misses"], r["iterations"], f"{r['wall_s']:.4f}", c.spec.backup,
                            "" if c.spec.c is None else c.spec.c, "" if c.spec.gamma is None else c.spec.gamma,
                            c.spec.reuse])
    return path


def _sweeps_csv(out: Path, cells: list[Cell], results: dict) -> Path:
    path = out / "sweeps.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env", "setting", "alpha", "mean_return", "stderr", "episodes", "chosen", "sweep_iterations",
                    "wall_s", "episodes_per_round", "rollout", "backup", "c", "gamma", "racing", "score"])
        for c in cells:
            if c.kind != "sweep":
                continue
            s = results[c.id][0]["sweep"]
            for a, sc in s["scores"].items():
                w.writerow([c.spec.env, c.label, a, sc, s["stderr"][a], s["episodes"][a],
                            float(a) == float(s["alpha"]), s["iterations"], f"{s['wall_s']:.3f}", c.sweep.episodes,
                            c.spec.rollout, c.spec.backup, "" if c.spec.c is None else c.spec.c,
                            "" if c.spec.gamma is None else c.spec.gamma,
                            "" if c.sweep.racing is None else c.sweep.racing, c.sweep.score])
    return path


__all__ = ["METHOD_NAMES", "optimum"]
