"""A slice of the generated quality suite: the defaults on problems nobody tuned for, against the optimum.

The seed is one the defaults were never measured on. A cell fails when the default's mean return is more
than 2 standard errors below 95 % of the exact optimum (the suite's target, with the noise of the episodes
allowed for); the seeds make the numbers the same at every run.
"""

from __future__ import annotations

import pytest

from agent.experiments.quality import QualityTask, budget_holds, ratio, run_task, suite, summary

SEED = 4099  # never used to choose a default


def _cells(names: tuple[str, ...]):
    cells = {c.name: c for c in suite(SEED, random_maps=2)}
    return [cells[n] for n in names]


def test_the_suite_is_the_same_for_a_seed_and_other_for_another() -> None:
    a, b, c = suite(SEED), suite(SEED), suite(SEED + 1)
    assert a == b and a != c
    assert {x.label for x in a} >= {"4x4", "8x8", "cliff 4x12", "cliff 8x20"}
    assert len(a) == 2 * 14 + 4 * 14 + 4 * 5  # 6 maps x 7 p x 2 limits, 4 cliffs x 5 p


@pytest.mark.slow
def test_the_default_holds_on_a_fresh_seeds_cells() -> None:
    random = next(c.label for c in suite(SEED, random_maps=2) if c.label.startswith("random"))
    names = ("8x8, p = 1/3, 200 steps", "4x4, p = 0.6, 100 steps", f"{random}, p = 0.7, 100 steps",
             "cliff 6x16, p = 0.3")
    rows = [run_task(QualityTask(c, methods=("default",), episodes=60, seed=SEED)) for c in _cells(names)]
    for row in rows:
        m = row["methods"]["default"]
        assert m["mean"] + 2 * m["stderr"] >= 0.95 * row["optimum"], (row["name"], ratio(row, "default"))
    assert summary(rows, "default")["cells"] == len(rows)


@pytest.mark.slow
def test_more_iterations_do_not_hurt() -> None:
    (cell,) = _cells(("4x4, p = 0.8, 100 steps",))
    row = run_task(QualityTask(cell, methods=("default",), episodes=60, seed=SEED, budgets=("10x",)))
    assert budget_holds(row, "default 10x"), row["methods"]


@pytest.mark.slow
def test_evaluate_gives_the_same_numbers_on_ray() -> None:
    """``--backend ray`` (evaluate, and the suite through the same backends) plays the same seeded episodes."""
    import pytest

    pytest.importorskip("ray")
    from agent.experiments.evaluate import EvalSpec, evaluate

    spec = EvalSpec("frozenlake", {"map": "4x4", "p": "0.7"}, iterations=20, episodes=6, seed=SEED, max_steps=100)
    local = evaluate(spec, workers=2, progress=False)
    ray = evaluate(spec, workers=2, progress=False, backend="ray")
    assert local["returns"] == ray["returns"] and local["alpha"] == ray["alpha"]
