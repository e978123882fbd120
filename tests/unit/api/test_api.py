"""The public API: the README's quick start runs as written, and importing it stays light."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import agent

ROOT = Path(__file__).resolve().parents[3]


def _quick_start() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python quick start"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_readme_quick_start_runs_as_written() -> None:
    code = _quick_start()
    assert len(code.strip().splitlines()) <= 16
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("action ") and lines[-1].startswith("alpha ")
    assert 0.0 <= float(lines[-1].split()[1]) <= 1.0


@pytest.mark.slow
def test_importing_the_api_loads_no_zenoh_pydantic_or_matplotlib() -> None:
    code = ("import sys, agent\n"
            "planner = agent.make_planner('cliffwalking', alpha=0.5)\n"
            "planner.decide(planner.model.initial(None), 0, agent.Budget(iterations=10), seed=0)\n"
            "print(','.join(m for m in ('zenoh', 'pydantic', 'matplotlib', 'schemas') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def test_make_planner_decides_on_every_builtin_tabular_env_and_is_seeded() -> None:
    for env in ("frozenlake", "cliffwalking"):
        planner = agent.make_planner(env, alpha=0.3, q="stale-vi")
        state = planner.model.initial(None)
        a = planner.decide(state, 0, agent.Budget(iterations=50), seed=7)
        b = planner.decide(state, 0, agent.Budget(iterations=50), seed=7)
        assert a.action == b.action and np.array_equal(a.g, b.g, equal_nan=True)
        assert a.iterations == 50 and a.q is not None


def test_the_protocols_describe_the_shipped_searches() -> None:
    for env in ("cartpole", "frozenlake"):
        search = agent.make_search(env)
        for name in ("model", "config", "search", "warm_up"):
            assert hasattr(search, name), (env, name)
        for name in ("name", "params", "n_actions", "max_steps", "initial", "step", "key", "state_vector"):
            assert hasattr(search.model, name), (env, name)


def test_pamcts_envs_lists_the_registered_environments(capsys) -> None:
    import json

    from agent.cli import main

    assert main(["envs", "--json"]) == 0
    rows = {r["env"]: r for r in map(json.loads, capsys.readouterr().out.splitlines())}
    assert {"cartpole", "frozenlake", "cliffwalking", "lunarlander"} <= set(rows)
    assert rows["frozenlake"]["tabular"] and not rows["cartpole"]["tabular"]
    assert rows["cartpole"]["daemon"] and rows["lunarlander"]["daemon"]  # LunarLander: from its snapshot
    assert "map" in rows["frozenlake"]["set"]


def test_an_unknown_environment_is_a_clear_error_with_exit_code_2(capsys) -> None:
    import pytest

    from agent.cli import main

    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--env", "pong", "--iterations", "5", "--episodes", "1"])
    assert e.value.code == 2
    assert "invalid choice: 'pong'" in capsys.readouterr().err


def test_the_public_names_and_their_old_aliases() -> None:
    import agent

    assert agent.get_env("cartpole").name == "cartpole" and "frozenlake" in agent.env_names()
    assert agent.get is agent.get_env and agent.names is agent.env_names  # 0.1.0's names, one more release
    assert set(agent.__all__) >= {"get_env", "env_names", "check_spec", "SpecCheckError", "CheckpointError"}
    assert all(hasattr(agent, n) for n in agent.__all__)
