"""The exact optimum (--method optimal) and the paper's bounds against exact values."""

from __future__ import annotations

import numpy as np
import pytest

from agent.envs import default_params, make_model, make_params
from agent.experiments.bounds import alpha_interval, bounds, paper_interval
from agent.experiments.evaluate import EvalSpec, evaluate
from agent.models import ParamError
from agent.pamcts import mix
from agent.policies.optimal import TabularQ, q_values


def test_optimal_value_of_the_paper_lake() -> None:
    m = make_model("frozenlake", make_params("frozenlake", {"p": "19/30"}))
    assert TabularQ(m, gamma=1.0).value(m.initial(None)) == pytest.approx(0.998, abs=1e-3)


def test_optimal_method_plays_its_value() -> None:
    r = evaluate(EvalSpec("cliffwalking", {"p": "0.1"}, "optimal", episodes=400, seed=1), workers=1, progress=False)
    assert r["optimal_value"] == pytest.approx(0.8025, abs=1e-3)
    assert abs(r["mean_return"] - r["optimal_value"]) < 3 * r["stderr"] + 0.01
    assert r["mean_iterations"] == 0


def test_optimal_needs_a_tabular_env() -> None:
    with pytest.raises(ParamError, match="tabular"):
        EvalSpec("cartpole", {}, "optimal").validate()


def test_eta_and_epsilon_by_hand() -> None:
    r = bounds("frozenlake", {"p": "19/30"})
    assert r["eta"] == pytest.approx(2 * 11 / 30)  # (1-p) off the intended cell + q + q onto new ones
    assert r["R"] == 1.0
    assert r["epsilon_bound"] == pytest.approx(0.99 * r["eta"] / 0.01**2)
    assert 0 < r["max_abs_q_diff"] < r["epsilon_bound"]  # Theorem 1 holds (and is very loose)
    c = bounds("cliffwalking", {"p": "0.3"})
    assert c["eta"] == pytest.approx(0.6)


def test_alpha_interval_algebra() -> None:
    assert alpha_interval(1.0, 0.0, 0.5) == (0.0, 0.5)  # α·1 ≤ 0.5
    assert alpha_interval(0.0, 1.0, 0.25) == (0.75, 1.0)  # 1 - α ≤ 0.25
    assert alpha_interval(1.0, 1.0, 0.5) is None
    assert paper_interval(2.0, 1.0, 0.5) == (0.0, 1.0)


def test_exact_interval_really_picks_the_optimal_action() -> None:
    # With Ḡ = Q*_t exactly (δ = 0), every α inside the exact interval picks a*_t.
    env, sets = "frozenlake", {"p": "19/30"}
    res = bounds(env, sets, delta=0.0)
    m0, mt = make_model(env, default_params(env)), make_model(env, make_params(env, sets))
    q0, qt = q_values(m0.tables, m0.max_steps)[0], q_values(mt.tables, mt.max_steps)[0]
    checked = 0
    for row in res["states"]:
        iv = row["alpha_exact"]
        if iv is None or row["psi_t"] <= 0:
            continue
        for alpha in np.linspace(iv[0], iv[1], 5):
            assert int(np.argmax(mix(q0[row["state"]], qt[row["state"]], float(alpha)))) == row["best_t"]
            checked += 1
    assert checked > 0
