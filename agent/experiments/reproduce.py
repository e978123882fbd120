"""``pamcts reproduce``: the paper's Table 1, figures, runtime table and noisy-model experiment.

    pamcts reproduce --out results/ [--quick] [--only ENV ...] [--workers W] [--backend local|ray] [--address A]

The work is a list of *cells* (:func:`agent.experiments.grid.build_cells`: the grid, the paper's settings
and numbers live there), each an :class:`~agent.experiments.evaluate.EvalSpec` (or an α sweep, or a DDQN
fine-tuning run) split into chunks of episodes. A finished chunk is written at once to
``OUT/cells/<id>.json``, so an interrupted run resumes where it stopped (finished chunks are
skipped; the id is a hash of what defines the chunk, so a changed grid never reuses stale numbers).
Cells run in three phases: α sweeps; evaluations (PA-MCTS cells with ``alpha="auto"`` take the α
their sweep chose); then the DDQN fine-tuning runs, whose target is the PA-MCTS return just measured.

Seeds: every evaluation uses ``pamcts evaluate``'s scheme (episode i: ``SeedSequence([seed, i])``),
so the methods of one setting meet the same episodes, and with an iteration budget the numbers do
not depend on the worker count or the backend (local pool or Ray). Wall-clock cells are not
repeatable by nature.

Outputs under OUT: ``episodes.csv`` (one row per episode of every cell), ``sweeps.csv`` (score per α
of every sweep), ``table1.md`` (Table 1's shape, ours beside the paper's, optimum for the tabular
envs), ``runtime.md``, ``noisy.md``, ``summary.json`` and ``figures/*.png``.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.alpha import SweepConfig
from agent.envs import get as get_env
from agent.envs import make_params
from agent.experiments.backends import LocalBackend, RayBackend, make_backend
from agent.experiments.evaluate import EvalSpec, build_planner, run_episode, stale_q
from agent.experiments.grid import SETTINGS, Cell, build_cells, sweep_spec
from agent.experiments.reproduce_report import write_outputs
from agent.experiments.stats import rows_of
from agent.models import ParamError

# ---------------------------------------------------------------------------------------------
# Chunks


def chunk_size(cell: Cell) -> int:
    """Episodes per task: small enough to spread one slow cell over the workers."""
    if cell.kind in ("sweep", "finetune"):
        return 1
    return 25 if get_env(cell.spec.env).tabular else 5


def chunks(cell: Cell) -> list[tuple[int, int]]:
    n = 1 if cell.kind in ("sweep", "finetune") else cell.spec.episodes
    k = chunk_size(cell)
    return [(i, min(i + k, n)) for i in range(0, n, k)]


# ---------------------------------------------------------------------------------------------
# Running one chunk (in a worker process or a Ray task)


def _sweep(spec: EvalSpec, opts: SweepConfig) -> dict[str, Any]:
    """The α sweep on ``spec``'s model, searching as its planner does."""
    from agent.alpha import select_alpha

    search = build_planner(sweep_spec(spec)).search  # warmed up
    res = select_alpha(search, stale_q(spec.env, spec.q_source, spec.checkpoint, search.model.params), opts,
                       seed=spec.seed)
    return res.to_dict()


def _episodes(spec: EvalSpec, lo: int, hi: int) -> list[dict[str, Any]]:
    planner = build_planner(spec)
    rows = []
    for i in range(lo, hi):
        t0 = time.perf_counter()
        r = run_episode(spec, planner, i)
        ms = np.asarray(r.pop("decision_ms"))
        rows.append({**r, "wall_s": time.perf_counter() - t0, "decisions": int(ms.size),
                     "mean_decision_ms": float(ms.mean()), "max_decision_ms": float(ms.max())})
    return rows


def _noisy_episodes(cell: Cell, lo: int, hi: int) -> list[dict[str, Any]]:
    """Episodes whose planner plans with a perceived gravity drawn per episode; the world keeps the truth."""
    from agent.envs import noisy_estimate

    spec = cell.spec
    true = make_params(spec.env, spec.sets)
    rows = []
    for i in range(lo, hi):
        rng = np.random.default_rng(np.random.SeedSequence([spec.seed, i, 7]))
        perceived = noisy_estimate(spec.env, true, {"gravity": cell.sigma}, rng)
        ep_spec = replace(spec, sets={**spec.sets, "gravity": repr(perceived.gravity)}, world_sets=spec.sets)
        sweep = None
        if cell.auto:
            sweep = _sweep(ep_spec, cell.sweep)
            ep_spec = replace(ep_spec, alpha=sweep["alpha"])
        row = _episodes(ep_spec, i, i + 1)[0]
        row["perceived_gravity"] = perceived.gravity
        if sweep is not None:
            row["alpha"] = sweep["alpha"]
            row["sweep_s"] = sweep["wall_s"]
        rows.append(row)
    return rows


def _finetune(cell: Cell, target: float) -> dict[str, Any]:
    """Fine-tune the shipped DDQN on the changed params until its greedy return reaches ``target``."""
    import torch

    from agent.policies import dqn
    from agent.policies.checkpoints import default_checkpoint, load_checkpoint

    spec = cell.spec
    params = make_params(spec.env, spec.sets)
    sd, meta = load_checkpoint(default_checkpoint(spec.env, "dqn"), env=spec.env, kind="dqn")
    base = dqn.default_config(spec.env)
    cap = cell.cap_s
    # Fine-tuning keeps exploring a little (the network already acts well) and checks often.
    # Tabular worlds are stochastic once changed: judge the greedy policy on 30 episodes, not 1.
    cfg = replace(base, steps=10 ** 7, eps_start=0.1, eps_end=0.02, eps_fraction=0.01,
                  learning_starts=min(base.learning_starts, 500), target_return=float(target),
                  eval_every=max(250, base.eval_every // 5),
                  eval_episodes=30 if get_env(spec.env).tabular else base.eval_episodes)
    torch.manual_seed(spec.seed)
    t0 = time.perf_counter()
    res = dqn.train(cfg, spec.seed, params=params, init={k: torch.as_tensor(v) for k, v in sd.items()},
                    max_wall_s=cap)
    wall = time.perf_counter() - t0
    best = res.meta["selection"]["best"]
    return {"target": float(target), "reached": bool(best and best["mean"] >= target), "wall_s": wall,
            "steps": res.meta["steps"], "best_eval": best, "cap_s": cap,
            "eval_episodes": cfg.eval_episodes}


def run_chunk(task: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk; ``task`` is plain data (``cell`` plus ``lo``/``hi`` and resolved inputs)."""
    cell: Cell = task["cell"]
    t0 = time.perf_counter()
    if cell.kind == "sweep":
        out: dict[str, Any] = {"sweep": _sweep(cell.spec, cell.sweep)}
    elif cell.kind == "finetune":
        out = {"finetune": _finetune(cell, task["target"])}
    elif cell.kind == "noisy":
        out = {"rows": _noisy_episodes(cell, task["lo"], task["hi"])}
    else:
        spec = cell.spec if not cell.auto else replace(cell.spec, alpha=task["alpha"])
        out = {"rows": _episodes(spec, task["lo"], task["hi"])}
        if cell.auto:
            out["alpha"] = task["alpha"]
    return {**out, "chunk_wall_s": time.perf_counter() - t0, "lo": task.get("lo", 0), "hi": task.get("hi", 1)}


# ---------------------------------------------------------------------------------------------
# Backends


# ---------------------------------------------------------------------------------------------
# Driver


@functools.cache
def _weights_sha(path: str) -> str:
    """The sha256 of a checkpoint's weights, as its sidecar records it (loading checks it matches)."""
    from agent.policies.checkpoints import checkpoint_paths

    return str(json.loads(checkpoint_paths(path)[1].read_text()).get("sha256", "?"))


def cell_nets(cell: Cell) -> dict[str, str]:
    """The networks a cell's numbers depend on, by weights sha256: a retrained checkpoint is a new
    definition even though the cell's spec is unchanged."""
    from agent.policies.checkpoints import default_checkpoint

    spec, nets = cell.spec, {}
    uses_q = spec.method in ("dqn", "pamcts") or spec.rollout == "stale-q" or cell.kind in ("sweep", "finetune")
    if uses_q and spec.q_source == "dqn":
        nets["dqn"] = _weights_sha(str(spec.checkpoint or default_checkpoint(spec.env, "dqn")))
    if spec.method == "alphazero":
        nets["alphazero"] = _weights_sha(str(spec.checkpoint or default_checkpoint(spec.env, "az")))
    return nets


@dataclass
class Store:
    """Finished chunks on disk: ``OUT/cells/<cell id>-<lo>.json``."""

    out: Path

    def path(self, cell: Cell, lo: int) -> Path:
        return self.out / "cells" / f"{cell.id}-{lo}.json"

    def get(self, cell: Cell, lo: int, hi: int, task: dict[str, Any] | None = None) -> dict | None:
        """The finished chunk, if it was run with this definition, these networks and these inputs
        (the α an auto-α cell took from its sweep, the target of a fine-tuning run)."""
        p = self.path(cell, lo)
        if not p.exists():
            return None
        d = json.loads(p.read_text())
        res = d["result"]
        ok = d.get("ident") == cell.ident() and res.get("hi") == hi and d.get("nets") == cell_nets(cell)
        if ok and task is not None and "alpha" in task:
            ok = res.get("alpha") == task["alpha"]
        if ok and task is not None and "target" in task:
            ok = res.get("finetune", {}).get("target") == task["target"]
        return res if ok else None

    def put(self, cell: Cell, lo: int, result: dict) -> None:
        p = self.path(cell, lo)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(".tmp")
        tmp.write_text(json.dumps({"ident": cell.ident(), "nets": cell_nets(cell), "label": cell.label,
                                   "result": result}))
        tmp.replace(p)  # atomic: a killed run never leaves half a chunk


def reproduce(out: str | Path, quick: bool = False, only: Iterable[str] | None = None, workers: int | None = None,
              backend: str = "local", address: str | None = None, progress: bool = True,
              seed: int = 0, report: bool = True) -> dict[str, Any]:
    """Run (or resume) the grid and write every output; returns the summary."""
    envs = list(only) if only else list(SETTINGS)
    for e in envs:
        if e not in SETTINGS:
            raise ParamError("only", f"{e!r}; accepted: {', '.join(SETTINGS)}")
    if backend not in ("local", "ray"):
        raise ParamError("backend", f"{backend!r}; accepted: local, ray")
    workers = max(1, workers or os.cpu_count() or 1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    cells = build_cells(envs, quick, seed)
    t0 = time.perf_counter()
    results: dict[str, dict[int, dict]] = defaultdict(dict)  # cell id -> lo -> chunk result
    stats = {"chunks": 0, "skipped": 0, "run": 0}
    sweeps = {c.id: c for c in cells if c.kind == "sweep"}

    def sweep_of(cell: Cell) -> dict:
        sid = Cell("sweep", sweep_spec(cell.spec), sweep=cell.sweep).id
        return results[sweeps[sid].id][0]["sweep"]

    def target_of(cell: Cell) -> float:
        # The best PA-MCTS return of the setting's Table 1 cells (fixed iterations, equal wall clock,
        # α swept at the evaluated budget), with the paper's search.
        best = [float(np.mean([r["return"] for r in rows_of(c, results)])) for c in cells
                if c.kind == "eval" and {"table", "wall", "matched"} & c.tags and c.spec.method == "pamcts"
                and c.auto and c.label == cell.label and c.spec.env == cell.spec.env and c.spec.backup == "mean"]
        if not best:
            raise RuntimeError(f"no PA-MCTS table cell for {cell.label}")
        return max(best)

    phases = [[c for c in cells if c.kind == "sweep"], [c for c in cells if c.kind in ("eval", "noisy")],
              [c for c in cells if c.kind == "finetune"]]
    total = sum(len(chunks(c)) for c in cells)
    bar = _Bar(progress, total)
    be = None
    try:
        for phase in phases:
            tasks = []
            for cell in phase:
                for lo, hi in chunks(cell):
                    stats["chunks"] += 1
                    task: dict[str, Any] = {"cell": cell, "lo": lo, "hi": hi}
                    if cell.kind == "eval" and cell.auto:
                        task["alpha"] = sweep_of(cell)["alpha"]
                    if cell.kind == "finetune":
                        task["target"] = target_of(cell)
                    done = store.get(cell, lo, hi, task)
                    if done is not None:
                        results[cell.id][lo] = done
                        stats["skipped"] += 1
                        bar.advance(skipped=True)
                        continue
                    tasks.append(task)
            if not tasks:
                continue
            if be is None:
                be = make_backend(backend, workers, address)
            # Slowest first (fewer idle workers at the end of a phase): CartPole / LunarLander, big budgets.
            tasks.sort(key=lambda t: -_cost_hint(t["cell"]))
            for task, res in be.map_unordered(run_chunk, tasks):
                cell = task["cell"]
                store.put(cell, task["lo"], res)
                results[cell.id][task["lo"]] = res
                stats["run"] += 1
                bar.advance(info=f"{cell.spec.env} {cell.label} {cell.spec.method}")
    finally:
        bar.close()
        if be is not None:
            be.close()
    wall = time.perf_counter() - t0
    compute = sum(r.get("chunk_wall_s", 0.0) for c in cells for r in results[c.id].values())
    summary = {"out": str(out), "quick": quick, "envs": envs, "backend": backend, "workers": workers,
               "cells": len(cells), **stats, "wall_s": wall, "compute_s": compute,
               "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
               "command": "pamcts " + " ".join(sys.argv[1:]) if "reproduce" in sys.argv else "reproduce()"}
    if report:
        summary["files"] = write_outputs(out, cells, results, summary, sweep_of)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _cost_hint(cell: Cell) -> float:
    """A rough relative cost of one chunk, to start the slow ones first (idle workers at a phase's end
    cost more than a good order saves). Units: iterations-equivalent model steps."""
    if cell.kind == "finetune":
        return 1e9
    s = cell.spec
    per_step = (s.iterations or 0) + 4000 * (s.budget_ms or 0)  # ~4k iterations per ms
    if cell.kind == "noisy" or cell.auto:
        per_step += 50  # the α sweep
    from agent.search.uct import has_kernel

    model = get_env(s.env).make_model()
    length = 50 if getattr(model, "tables", None) is not None else model.max_steps  # tabular episodes end early
    mult = 20 if s.method == "alphazero" else 1  # Python PUCT with network calls
    if not has_kernel(model):
        mult *= 30  # the model stepped from Python (LunarLander: Box2D)
    return mult * per_step * length


class _Bar:
    """A rich progress bar over chunks with an ETA (or nothing)."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.p = None
        if enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.p = Progress(TextColumn("reproduce"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                              TimeRemainingColumn(), TextColumn("{task.fields[info]}"),
                              console=Console(file=sys.stderr))
            self.task = self.p.add_task("cells", total=total, info="")
            self.p.start()

    def advance(self, skipped: bool = False, info: str = "") -> None:
        if self.p is not None:
            self.p.update(self.task, advance=1, info="(resumed)" if skipped else info)

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()


__all__ = ["LocalBackend", "RayBackend", "Store", "cell_nets", "chunks", "reproduce", "run_chunk"]
