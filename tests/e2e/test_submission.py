"""``pamcts nsgym submission``: our entry written into a stand-in of the competition template and run by its checks
and its evaluator (tests/fixtures/comp_template, written from the template's documented interface)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ns_gym", reason="ns-gym is an optional extra: pip install -e '.[nsgym]'")

from agent.cli import main  # noqa: E402
from agent.experiments.submission import FILES, MARK  # noqa: E402

STAND_IN = Path(__file__).resolve().parents[1] / "fixtures" / "comp_template"


@pytest.fixture
def template(tmp_path: Path) -> Path:
    """A fresh copy of the stand-in with our entry written into it (20 iterations a decision, a user's agent for
    Ant-v5 instead of PA-MCTS's)."""
    root = tmp_path / "template"
    shutil.copytree(STAND_IN, root)
    assert main(["nsgym", "submission", "--template", str(root), "--iterations", "20",
                 "--model-free", "zero_agent:make", "--model-free-env", "Ant-v5"]) == 0
    return root


def run_in(root: Path, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """``python ARGS`` in the template, as its evaluator runs (its root and ``src`` importable)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)]), "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, *args], cwd=root, env=env, capture_output=True, text=True, timeout=timeout)


def test_written_files_are_ours_and_the_stubs_kept(template: Path) -> None:
    for name in FILES:
        assert (template / name).read_text().startswith(MARK)
        backup = template / (name + ".before-pamcts")
        assert "NotImplementedError" in backup.read_text()


@pytest.mark.slow
def test_the_templates_checks_pass(template: Path) -> None:
    out = run_in(template, "check_interface.py")
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
def test_the_evaluator_runs_every_env_and_level(template: Path) -> None:
    out = run_in(template, "evaluator.py", "--episodes", "2")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert {(r["env"], r["level"]) for r in rows} == {(e, lv) for e in ("StandInNSFrozenLake-v0",
                                                                      "StandInNSCartPole-v0", "StandInNSAnt-v0")
                                                     for lv in ("notify-full", "notify-change", "notify-none")}
    for r in rows:
        assert r["model_based"] == (r["env"] != "StandInNSAnt-v0"), r
        assert len(r["returns"]) == 2
    cart = [x for r in rows if r["env"] == "StandInNSCartPole-v0" for x in r["returns"]]
    assert min(cart) >= 200, cart  # NS-Gym's MCTS baseline averages about 100 here


@pytest.mark.slow
def test_set_seed_replays_an_episode(template: Path) -> None:
    out = run_in(template, "evaluator.py", "--seed-check")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["same"] is True


def test_written_again_over_our_own_files(template: Path) -> None:
    assert main(["nsgym", "submission", "--template", str(template), "--budget-ms", "5"]) == 0
    assert "'budget_ms': 5.0" in (template / "submission.py").read_text()
    assert "'ppo'" in (template / "submission.py").read_text()
    assert "NotImplementedError" in (template / "submission.py.before-pamcts").read_text()  # the stub, still kept


def test_a_foreign_file_is_never_lost(template: Path, capsys: pytest.CaptureFixture) -> None:
    (template / "submission.py").write_text("# the user's own entry\n")
    assert main(["nsgym", "submission", "--template", str(template)]) == 2
    assert "before-pamcts exists already" in capsys.readouterr().err
    assert (template / "submission.py").read_text() == "# the user's own entry\n"


@pytest.mark.parametrize("args, field", [(["--budget-ms", "-1"], "budget_ms"), (["--iterations", "0"], "iterations"),
                                         (["--model-free", "nope"], "model_free")])
def test_bad_options_name_the_field(template: Path, capsys: pytest.CaptureFixture, args: list[str],
                                    field: str) -> None:
    before = (template / "submission.py").read_text()
    assert main(["nsgym", "submission", "--template", str(template), *args]) == 2
    assert f"error: {field}" in capsys.readouterr().err
    assert (template / "submission.py").read_text() == before


def test_not_a_template(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["nsgym", "submission", "--template", str(tmp_path)]) == 2
    assert "not a checkout of the competition template" in capsys.readouterr().err


@pytest.mark.slow
def test_the_evaluator_plays_the_ant_with_pa_mcts_and_the_templates_ppo(tmp_path: Path) -> None:
    """Written without ``--model-free-env``, the entry plays Ant-v5 with PA-MCTS (a ``ModelBasedAgent``) at every
    notification level, its actions inside the action space."""
    root = tmp_path / "template"
    shutil.copytree(STAND_IN, root)
    assert main(["nsgym", "submission", "--template", str(root), "--iterations", "8"]) == 0
    out = run_in(root, "evaluator.py", "--episodes", "1", "--max-steps", "15")
    assert out.returncode == 0, out.stderr
    ant = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{") and "Ant" in line]
    assert len(ant) == 3 and all(r["model_based"] and len(r["returns"]) == 1 for r in ant), ant


def test_a_model_free_env_pa_mcts_does_not_plan_is_refused_naming_it(tmp_path: Path) -> None:
    root = tmp_path / "template"
    shutil.copytree(STAND_IN, root)
    assert main(["nsgym", "submission", "--template", str(root), "--model-free-env", "Humanoid-v5"]) == 2
