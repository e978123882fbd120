"""The CLI contract other tools depend on: JSON fields, exit codes, worker-count independence."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

EVAL_KEYS = {"env", "params", "method", "alpha", "iterations", "budget_ms", "episodes", "mean_return", "stderr",
             "decisions", "mean_decision_ms", "p99_decision_ms", "wall_s"}
BENCH_KEYS = {"iterations_per_s", "model_steps_per_s", "decision_ms_p50", "decision_ms_p99", "peak_rss_mb"}


def pamcts(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True, timeout=300)


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def cliff_runs() -> tuple[dict, dict]:
    args = ("evaluate", "--env", "cliffwalking", "--set", "p=0.1", "--method", "pamcts", "--alpha", "0.5",
            "--iterations", "100", "--episodes", "6", "--seed", "11", "--json")
    one = pamcts(*args, "--workers", "1")
    two = pamcts(*args, "--workers", "2")
    assert one.returncode == 0, one.stderr
    assert two.returncode == 0, two.stderr
    return last_json(one.stdout), last_json(two.stdout)


@pytest.mark.slow
def test_evaluate_json_contract(cliff_runs) -> None:
    r, _ = cliff_runs
    assert EVAL_KEYS <= set(r)
    assert r["env"] == "cliffwalking" and r["method"] == "pamcts" and r["alpha"] == 0.5
    assert r["params"] == {"p": 0.1} and r["iterations"] == 100 and r["budget_ms"] is None
    assert r["episodes"] == 6 and r["decisions"] >= 6
    assert 0.0 <= r["mean_return"] <= 0.88


def test_same_seed_same_numbers_whatever_the_worker_count(cliff_runs) -> None:
    one, two = cliff_runs
    assert one["returns"] == two["returns"] and one["decisions"] == two["decisions"]


@pytest.mark.slow
def test_evaluate_with_a_time_budget_on_cartpole() -> None:
    p = pamcts("evaluate", "--env", "cartpole", "--set", "gravity=50", "--method", "mcts", "--budget-ms", "2",
               "--episodes", "2", "--max-steps", "40", "--workers", "1", "--json")
    assert p.returncode == 0, p.stderr
    r = last_json(p.stdout)
    assert r["budget_ms"] == 2.0 and r["iterations"] is None and r["mean_return"] == 40.0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--set", "wind=3"), "wind"),
        (("--set", "gravity=-1"), "gravity"),
        (("--set", "gravity"), "KEY=VALUE"),
        (("--method", "pamcts", "--alpha", "2"), "alpha"),
    ],
)
def test_bad_input_exits_2_naming_the_key(args: tuple, needle: str) -> None:
    p = pamcts("evaluate", "--env", "cartpole", "--iterations", "10", "--episodes", "1", *args)
    assert p.returncode == 2
    assert needle in p.stderr


def test_unknown_env_exits_2() -> None:
    p = pamcts("evaluate", "--env", "pong", "--iterations", "10")
    assert p.returncode == 2 and "pong" in p.stderr


def test_bench_json_contract() -> None:
    p = pamcts("bench", "--env", "frozenlake", "--set", "p=1/3", "--iterations", "200", "--decisions", "20",
               "--json")
    assert p.returncode == 0, p.stderr
    r = last_json(p.stdout)
    assert BENCH_KEYS <= set(r)
    assert r["iterations_per_s"] > 0 and r["decisions"] == 20


@pytest.mark.slow
def test_demo_runs_and_changes_gravity() -> None:
    p = pamcts("demo", "--single-process", "--steps", "30", "--change-at", "10", "--budget-ms", "2")
    assert p.returncode == 0, p.stderr
    assert "gravity changed to 50.0" in p.stdout and "return" in p.stdout


@pytest.mark.slow
def test_evaluate_lunarlander_end_to_end() -> None:
    p = pamcts("evaluate", "--env", "lunarlander", "--set", "wind_power=10", "--method", "mcts", "--iterations", "4",
               "--episodes", "1", "--max-steps", "8", "--workers", "1", "--json")
    assert p.returncode == 0, p.stderr
    r = last_json(p.stdout)
    assert r["params"]["wind_power"] == 10.0 and r["decisions"] == 8 and r["mean_iterations"] == 4


def test_max_depth_reaches_the_search_and_is_checked() -> None:
    from agent.cli import build_parser
    from agent.cli.common import eval_spec
    from agent.experiments.evaluate import build_planner

    args = build_parser().parse_args(["evaluate", "--env", "cartpole", "--method", "mcts", "--iterations", "5",
                                      "--max-depth", "7"])
    assert build_planner(eval_spec(args)).search.config.max_depth == 7
    bad = pamcts("evaluate", "--env", "cartpole", "--method", "mcts", "--iterations", "5", "--max-depth", "0")
    assert bad.returncode == 2 and "max_depth: 0 is outside the accepted range [1, 100000]" in bad.stderr


def test_set_help_lists_the_keys_of_the_chosen_env() -> None:
    from agent.cli import build_parser

    def set_help(argv: list[str]) -> str:
        sub = next(a for a in build_parser(argv)._actions if a.dest == "cmd")
        return next(a.help for a in sub.choices["evaluate"]._actions if a.dest == "set")

    assert "cliffwalking's keys: p, rows, cols" in set_help(["evaluate", "--env", "cliffwalking"])
    everything = set_help([])
    assert "cartpole: gravity, masspole" in everything and "frozenlake: p, slip, map" in everything


def test_an_env_module_that_does_not_import_is_an_error_naming_it() -> None:
    import os

    env = {**os.environ, "PAMCTS_ENV_MODULES": "no_such_envs_module"}
    p = subprocess.run([sys.executable, "-m", "agent.cli", "envs"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "PAMCTS_ENV_MODULES: module 'no_such_envs_module' cannot be imported" in p.stderr


@pytest.mark.slow
def test_warm_compiles_an_agents_code_into_numbas_disk_cache(tmp_path) -> None:
    import os

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    first = subprocess.run([sys.executable, "-m", "agent.cli", "warm", "--env", "frozenlake"], capture_output=True,
                           text=True, timeout=600, env=env)
    assert first.returncode == 0, first.stderr
    assert set(last_json(first.stdout)["warmed"]) == {"frozenlake"}
    cached = list((tmp_path / "numba").rglob("*.nbi"))
    assert cached, "nothing was written to numba's cache"
    again = subprocess.run([sys.executable, "-m", "agent.cli", "warm", "--env", "frozenlake"], capture_output=True,
                           text=True, timeout=600, env=env)
    assert again.returncode == 0, again.stderr
    assert last_json(again.stdout)["warmed"]["frozenlake"] < last_json(first.stdout)["warmed"]["frozenlake"]
    assert sorted((tmp_path / "numba").rglob("*.nbi")) == sorted(cached)  # loaded, not compiled again
    bad = pamcts("warm", "--env", "nope")
    assert bad.returncode == 2 and "nope" in bad.stderr


@pytest.mark.slow  # trains 200 SAC steps (seconds)
def test_train_sac_writes_a_policy_that_loads_and_refuses_bad_input(tmp_path) -> None:
    from agent.policies.sb3 import load_policy

    p = pamcts("train", "sac", "--gym-env", "Pendulum-v1", "--make", "g=9.81", "--steps", "200",
               "--out", str(tmp_path / "sub" / "p"))
    assert p.returncode == 0, p.stderr
    meta = json.loads(p.stdout.strip().splitlines()[-1])
    assert meta["kind"] == "sac" and meta["params"] == {"g": 9.81} and meta["steps"] == 200
    policy = load_policy(tmp_path / "sub" / "p.npz")
    action = policy.mean_action(np.array([1.0, 0.0, 0.0]))
    assert action.shape == (1,) and -2.0 <= action[0] <= 2.0
    for args, field in ((("--gym-env", "Pendulum-v1", "--steps", "0"), "steps"),
                        (("--gym-env", "CartPole-v1"), "gym_env"), (("--gym-env", "Nope-v9"), "gym_env"),
                        (("--gym-env", "Pendulum-v1", "--make", "q=3"), "make"),
                        (("--gym-env", "Pendulum-v1", "--make", "g"), "make")):
        bad = pamcts("train", "sac", *args, "--out", str(tmp_path / "x"))
        assert bad.returncode == 2 and f"error: {field}" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_box_envs_evaluate_and_sweep_from_the_cli_the_same_numbers_for_a_seed() -> None:
    """Pendulum (a box action): evaluate's default and the stale policy alone, the same numbers again for the same seed,
    and select-alpha's sweep; MountainCarContinuous and the Ant evaluate one short episode."""
    args = ("evaluate", "--env", "pendulum", "--set", "m=2", "--iterations", "20", "--episodes", "2", "--seed", "3",
            "--workers", "1", "--json")
    runs = [pamcts(*args), pamcts(*args), pamcts(*args, "--method", "dqn")]
    assert all(p.returncode == 0 for p in runs), runs[0].stderr
    first, again, stale = (last_json(p.stdout) for p in runs)
    assert first["returns"] == again["returns"] and first["alpha"] == 0.5 and stale["alpha"] == 1.0
    assert first["mean_iterations"] == 20 and stale["mean_iterations"] == 0
    assert first["model_steps_per_s"] > 0 and stale["model_steps_per_s"] == 0
    sweep = pamcts("select-alpha", "--env", "pendulum", "--set", "l=1.5", "--iterations", "5", "--sweep-episodes", "1",
                   "--horizon", "10", "--json")
    assert sweep.returncode == 0, sweep.stderr
    assert set(last_json(sweep.stdout)["scores"]) == {"0.0", "0.25", "0.5", "0.75", "1.0"}
    for env, sets in (("mountaincar_continuous", "power=0.0009"), ("ant", "torso_mass=0.65")):
        p = pamcts("evaluate", "--env", env, "--set", sets, "--iterations", "4", "--episodes", "1", "--max-steps",
                   "20", "--workers", "1", "--json")
        assert p.returncode == 0, p.stderr
        assert last_json(p.stdout)["decisions"] == 20


@pytest.mark.parametrize(("args", "needle"), [(("--c", "2"), "c"), (("--method", "optimal"), "method"),
                                              (("--set", "m=0"), "m"), (("--backup", "bellman"), "backup")])
def test_a_box_env_refuses_what_its_search_does_not_take_exit_2(args: tuple, needle: str) -> None:
    p = pamcts("evaluate", "--env", "pendulum", "--iterations", "5", "--episodes", "1", *args)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


def test_train_ppo_refuses_a_discrete_env_and_bad_steps_exit_2(tmp_path) -> None:
    p = pamcts("train", "ppo", "--gym-env", "CartPole-v1", "--steps", "10", "--out", str(tmp_path / "p"))
    assert p.returncode == 2 and "gym_env" in p.stderr and "Box" in p.stderr
    p = pamcts("train", "ppo", "--gym-env", "Pendulum-v1", "--steps", "0", "--out", str(tmp_path / "p"))
    assert p.returncode == 2 and "steps" in p.stderr
