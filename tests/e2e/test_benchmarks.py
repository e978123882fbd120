"""Every benchmark and study script imports (its imports of the code it measures still resolve) and has a
``main``; each is listed in its folder's README with the result files it produced, which exist."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = (ROOT / "benchmarks", ROOT / "studies")
SCRIPTS = sorted(p for folder in FOLDERS for p in folder.glob("*.py"))


def test_there_are_benchmarks_and_studies() -> None:
    assert len(list(FOLDERS[0].glob("*.py"))) >= 10 and len(list(FOLDERS[1].glob("*.py"))) >= 5


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_script_imports(path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(path.parent))  # as when it is run: its folder is on sys.path
    spec = importlib.util.spec_from_file_location(f"{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    assert callable(getattr(module, "main", None)), f"{path.name} has no main()"


def _listed(folder: Path) -> dict[str, list[str]]:
    """README rows: script -> the result files (``results/...``) named in its row."""
    rows = {}
    for line in (folder / "README.md").read_text().splitlines():
        cells = line.split("|")
        if len(cells) > 3 and (m := re.search(r"`([\w.]+\.(?:py|sh))`", cells[1])):
            rows[m.group(1)] = re.findall(r"`(results/[^`*]+)`", line)
    return rows


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_every_script_is_listed_with_its_results(folder: Path) -> None:
    listed = _listed(folder)
    scripts = sorted(p.name for p in folder.iterdir() if p.suffix in (".py", ".sh") and not p.name.startswith("_"))
    assert sorted(listed) == scripts
    missing = [f for files in listed.values() for f in files if not (ROOT / f).exists()]
    assert missing == []


def _load(path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(path.parent))
    spec = importlib.util.spec_from_file_location(f"{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    return module


def test_nsgym_criteria_regret_and_recovery(monkeypatch: pytest.MonkeyPatch) -> None:
    """benchmarks/nsgym.py: recovery is the first step from which the mean cumulative reward stays at most 1 s.e.
    below the oracle's (above it counts); regret the oracle's mean return minus the row's."""
    bench = _load(ROOT / "benchmarks" / "nsgym.py", monkeypatch)
    oracle = {"cell": "c", "agent": "oracle", "level": "full", "mean": 3.0,
              "curves": [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]}
    late = {"cell": "c", "agent": "a", "level": "full", "mean": 3.0, "curves": [[0.0, 2.0, 3.0], [0.0, 2.0, 3.0]]}
    never = {"cell": "c", "agent": "b", "level": "none", "mean": 1.0, "curves": [[0.0, 1.0], [0.0, 1.0]]}
    assert bench.recovery(oracle, oracle) == 0
    assert bench.recovery(late, oracle) == 1
    assert bench.recovery(never, oracle) is None  # an ended episode keeps its return: 1 against 3 at the end
    assert bench.recovery(oracle, late) == 0  # above the oracle from the start
    scored = {r["agent"]: r for r in bench.criteria([oracle, late, never])}
    assert scored["b"]["regret"] == 2.0 and "regret" not in scored["oracle"] and "curves" not in scored["a"]


def test_nsgym_criteria_rows_and_nsgyms_ddqn_baseline(monkeypatch: pytest.MonkeyPatch) -> None:
    """benchmarks/nsgym.py: the frozen policies play one row, NS-Gym's searches a full and a none row of
    ``--search-episodes``; ``ddqn`` is NS-Gym's DQNAgent on the network it ships, greedy on what it outputs."""
    pytest.importorskip("ns_gym")
    import torch

    bench = _load(ROOT / "benchmarks" / "nsgym.py", monkeypatch)
    rows = bench.tasks(["cart"], ["ddqn", "stale", "mcts", "ours"], 10, 42, search_episodes=2)
    assert [r[2] for r in rows if r[1] == "ddqn"] == ["full"] and [r[2] for r in rows if r[1] == "stale"] == ["full"]
    assert [(r[2], r[3]) for r in rows if r[1] == "mcts"] == [("full", 2), ("none", 2)]
    assert [(r[2], r[3]) for r in rows if r[1] == "ours"] == [("full", 10), ("flag", 10), ("none", 10)]
    act = bench.study.make_player(bench.study.CELLS["cart"], "ddqn")
    import ns_gym

    path = Path(ns_gym.__file__).parent / "benchmark_algorithms/DDQN/DDQN_models/CartPole_DDQN_Determenistic.pth"
    weights = torch.load(path, map_location="cpu", weights_only=True)
    layers = [(weights[f"layers.{i}.weight"], weights[f"layers.{i}.bias"]) for i in (0, 2, 4)]

    def greedy(s: np.ndarray) -> int:
        x = torch.as_tensor(s, dtype=torch.float32)
        for i, (w, b) in enumerate(layers):
            x = x @ w.T + b
            x = torch.relu(x) if i < 2 else x
        return int(torch.argmax(x))

    env = bench.study.CELLS["cart"].build("full")
    obs, _ = env.reset(seed=42)
    for _ in range(30):
        a = act(obs, env.get_planning_env())
        assert a == greedy(np.asarray(obs["state"]))
        obs, _, term, trunc, _ = env.step(a)
        assert not (term or trunc)
