"""``pamcts reproduce``: the quick grid end to end, resume, Ray == local, and α-selection's picks."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from agent.alpha import select_alpha
from agent.envs import make_params, make_search
from agent.experiments.evaluate import stale_q
from agent.experiments.grid import SETTINGS, build_cells
from agent.experiments.reproduce import Store, cell_nets, chunks, reproduce
from agent.models import ParamError

EXPECTED = ["episodes.csv", "sweeps.csv", "table1.md", "table1.json", "runtime.md", "noisy.md", "summary.json",
            "figures/noisy_model.png", "figures/reward_vs_iterations_cartpole.png",
            "figures/alpha_heatmap_cartpole.png", "figures/reward_vs_iterations_frozenlake.png",
            "figures/alpha_heatmap_frozenlake.png"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, dict]:
    """``pamcts reproduce --quick`` through the real CLI, all four environments."""
    out = tmp_path_factory.mktemp("repro") / "results"
    p = subprocess.run([sys.executable, "-m", "agent.cli", "reproduce", "--quick", "--out", str(out), "--workers", "2",
                        "--no-progress", "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, json.loads(p.stdout.strip().splitlines()[-1])


def _returns(out: Path) -> dict[tuple[str, str], str]:
    """(cell, episode) -> return, for the cells with an iteration budget (wall-clock cells are not repeatable)."""
    with (out / "episodes.csv").open() as f:
        return {(r["cell"], r["episode"]): r["return"] for r in csv.DictReader(f) if r["budget_ms"] == ""}


@pytest.mark.slow
def test_quick_end_to_end(quick_run) -> None:
    out, summary = quick_run
    for name in EXPECTED:
        assert (out / name).stat().st_size > 0, name
    assert summary["run"] == summary["chunks"] and summary["skipped"] == 0
    table = (out / "table1.md").read_text()
    for env in ("cartpole", "frozenlake", "cliffwalking", "lunarlander"):
        assert f"## {env}" in table
    assert "optimum" in table and "0.936 ± 0.009" in table  # the paper's number beside ours
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert {r["method"] for r in rows} == {"dqn", "mcts", "alphazero", "pamcts", "optimal"}
    assert any(r["sigma"] == "1.0" and r["perceived_gravity"] for r in rows)  # the noisy-model cells
    # Bellman backups with and without graph reuse are separate cells, told apart in the CSV and the table.
    bell = {(r["method"], r["reuse"]) for r in rows if r["backup"] == "bellman" and r["env"] == "frozenlake"}
    assert bell == {("mcts", "False"), ("mcts", "True"), ("pamcts", "False"), ("pamcts", "True")}
    assert "Bellman backups + graph reuse: PA-MCTS / MCTS" in table
    data = json.loads((out / "table1.json").read_text())
    assert data["frozenlake"]["p=1"]["optimum"] == pytest.approx(1.0)
    assert {"mcts_bellman_reuse_10", "pamcts_bellman_reuse_table"} <= set(data["frozenlake"]["p=1"])
    assert data["alpha_selection_matched_within_1se"]["of"] > 0 and "α swept at this budget" in table
    assert data["alpha_selection_raced_within_1se"]["of"] > 0 and "the same, racing" in table
    assert data["alpha_selection_tables_within_1se"]["of"] == 5 and "the same, on the tables" in table
    sweeps = list(csv.DictReader((out / "sweeps.csv").open()))
    assert {r["score"] for r in sweeps} == {"episodes", "margin", "tables"}  # margin: the CartPole defaults column
    assert "Re-train DDQN" in (out / "runtime.md").read_text()
    # The figure PNGs are real images.
    assert (out / "figures/alpha_heatmap_frozenlake.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_resume_skips_finished_cells(quick_run) -> None:
    out, first = quick_run
    before = _returns(out)
    again = reproduce(out, quick=True, workers=1, progress=False)
    assert again["run"] == 0 and again["skipped"] == first["chunks"]
    # Delete one finished chunk: exactly that one is run again, with the same numbers.
    cell = next(c for c in build_cells(["frozenlake"], quick=True) if c.kind == "eval" and c.spec.method == "mcts"
                and c.spec.iterations)
    Store(out).path(cell, 0).unlink()
    third = reproduce(out, quick=True, workers=1, progress=False)
    assert third["run"] == 1
    assert _returns(out) == before


def test_changed_grid_does_not_reuse_stale_numbers(tmp_path) -> None:
    cell = next(c for c in build_cells(["cliffwalking"], quick=True) if c.kind == "eval")
    store = Store(tmp_path)
    store.put(cell, 0, {"rows": [], "hi": 3})
    assert store.get(cell, 0, 3) == {"rows": [], "hi": 3}
    assert store.get(cell, 0, 2) is None  # another episode range
    p = store.path(cell, 0)
    d = json.loads(p.read_text())
    d["ident"]["spec"]["iterations"] = 999  # a file whose definition no longer matches is ignored
    p.write_text(json.dumps(d))
    assert store.get(cell, 0, 3) is None


def test_retrained_network_or_new_alpha_does_not_reuse_stale_numbers(tmp_path) -> None:
    cells = build_cells(["frozenlake"], quick=True)
    auto = next(c for c in cells if c.kind == "eval" and c.auto)
    assert set(cell_nets(auto)) == {"dqn"}  # PA-MCTS depends on the stale DDQN's weights
    az = next(c for c in cells if c.kind == "eval" and c.spec.method == "alphazero")
    assert set(cell_nets(az)) == {"alphazero"}
    mcts = next(c for c in cells if c.kind == "eval" and c.spec.method == "mcts" and c.spec.rollout == "uniform")
    assert cell_nets(mcts) == {}
    store = Store(tmp_path)
    store.put(auto, 0, {"rows": [], "hi": 4, "alpha": 0.5})
    assert store.get(auto, 0, 4, {"alpha": 0.5}) is not None
    assert store.get(auto, 0, 4, {"alpha": 0.55}) is None  # its sweep now picks another α
    p = store.path(auto, 0)
    d = json.loads(p.read_text())
    d["nets"]["dqn"] = "0" * 64  # run with other weights than the shipped checkpoint's
    p.write_text(json.dumps(d))
    assert store.get(auto, 0, 4, {"alpha": 0.5}) is None
    del d["nets"]  # or with unrecorded ones
    p.write_text(json.dumps(d))
    assert store.get(auto, 0, 4, {"alpha": 0.5}) is None


@pytest.mark.slow
def test_ray_and_local_give_identical_numbers(tmp_path) -> None:
    pytest.importorskip("ray")
    local = reproduce(tmp_path / "local", quick=True, only=["frozenlake"], workers=2, progress=False)
    ray = reproduce(tmp_path / "ray", quick=True, only=["frozenlake"], workers=2, backend="ray", progress=False)
    assert local["chunks"] == ray["chunks"] and ray["backend"] == "ray"
    a, b = _returns(tmp_path / "local"), _returns(tmp_path / "ray")
    assert a and a == b
    assert (tmp_path / "local/sweeps.csv").read_text().count("\n") > 1

    def sweeps(root: str) -> list[dict[str, str]]:  # every column but the wall time
        return [{k: v for k, v in r.items() if k != "wall_s"}
                for r in csv.DictReader((tmp_path / root / "sweeps.csv").open())]

    assert sweeps("local") == sweeps("ray") and {r["rollout"] for r in sweeps("local")} >= {"uniform", "paper"}


def test_bad_arguments() -> None:
    with pytest.raises(ParamError, match="only"):
        reproduce("/tmp/never", only=["pong"], progress=False)
    with pytest.raises(ParamError, match="backend"):
        reproduce("/tmp/never", backend="spark", progress=False)
    p = subprocess.run([sys.executable, "-m", "agent.cli", "reproduce", "--workers", "0", "--out", "/tmp/never"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "workers" in p.stderr


def test_grid_shape() -> None:
    cells = build_cells(["frozenlake", "cliffwalking", "cartpole", "lunarlander"], quick=False)
    ids = [c.id for c in cells]
    assert len(ids) == len(set(ids))
    table = [c for c in cells if "table" in c.tags]
    # Table 1: every setting of the paper with DDQN, MCTS, AlphaZero and PA-MCTS (α chosen by the sweep).
    assert {(c.spec.env, c.label) for c in table} == {
        (e, lab) for e, labs in (("cartpole", 8), ("frozenlake", 5), ("cliffwalking", 4), ("lunarlander", 4))
        for lab in SETTINGS[e]} and len(table) > 80
    eps = {c.spec.env: c.spec.episodes for c in table if c.spec.method == "pamcts" and c.auto and "table" in c.tags}
    assert eps == {"cartpole": 30, "frozenlake": 100, "cliffwalking": 100, "lunarlander": 30}
    assert any(c.kind == "noisy" and c.sigma == 10.0 for c in cells)
    assert all(lo < hi for c in cells for lo, hi in chunks(c))
    # the column of our defaults where they differ from the paper's: CartPole's α scored by the margin
    defaults = [c for c in cells if "defaults" in c.tags]
    assert {c.spec.env for c in defaults} == {"cartpole"} and len(defaults) == 8
    assert {c.sweep.score for c in defaults} == {"margin"}


def test_selection_stationary_lake_picks_one() -> None:
    search = make_search("frozenlake", make_params("frozenlake", {}))
    res = select_alpha(search, stale_q("frozenlake"), seed=0)  # the default grid 0, 0.05, ..., 1
    assert res.tie and res.alpha == 0.0  # every α wins every episode: a tie, which goes to the smallest α


def test_selection_uniform_lake_picks_near_zero() -> None:
    # At p = 1/3 the stale policy walks into the holes: the sweep must lean on the search. At 25
    # iterations per decision the faithful search cannot tell α apart here (every α scores
    # 0.1–0.2), so the tabular sweep runs at 100 (what reproduce uses; README).
    search = make_search("frozenlake", make_params("frozenlake", {"p": "1/3"}))
    res = select_alpha(search, stale_q("frozenlake"), iterations=100, seed=0)
    assert res.alpha <= 0.25
    assert 1.0 not in res.history[-1]  # the stale policy alone did not survive the halving
