"""UCT / PA-MCTS: budgets, determinism, the α limits, and value iteration."""

from __future__ import annotations

import time

import numpy as np
import pytest

from agent.envs import make_model, make_params, make_search
from agent.models import ParamError
from agent.models.tabular import TabularState
from agent.pamcts import Planner, choose, choose_one, mix
from agent.policies.optimal import TabularQ, q_values
from agent.search.reference import ReferenceSearch
from agent.search.types import Budget, SearchConfig
from agent.search.uct import UCTSearch


@pytest.fixture(scope="module")
def lake():
    return make_model("frozenlake", make_params("frozenlake", {"p": "1/3"}))


def test_iteration_budget_is_exact_and_seeded(lake) -> None:
    s = UCTSearch(lake)
    a = s.search(lake.initial(None), 0, Budget(iterations=500), seed=3)
    b = s.search(lake.initial(None), 0, Budget(iterations=500), seed=3)
    c = s.search(lake.initial(None), 0, Budget(iterations=500), seed=4)
    assert a.iterations == 500 and a.visits.sum() == 500
    np.testing.assert_array_equal(a.visits, b.visits)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.values, c.values)


@pytest.mark.parametrize("env", ["cartpole", "frozenlake", "cliffwalking"])
def test_time_budget_returns_by_its_deadline(env: str) -> None:
    search = make_search(env, make_params(env, {}))
    search.warm_up()
    state = search.model.initial(np.random.default_rng(0))
    for budget_ms in (1.0, 5.0, 20.0):
        t0 = time.perf_counter()
        r = search.search(state, 0, Budget(ms=budget_ms), seed=1)
        wall = (time.perf_counter() - t0) * 1e3
        assert r.iterations > 0
        # generous slack: this machine is shared; benchmarks measure the real p99
        assert wall < budget_ms + 15.0


def test_a_stale_rate_cannot_overrun_the_budget(monkeypatch) -> None:
    # A simulated clock: iterations cost 1/175k s (CartPole at an episode's start), but the rate carried
    # over from the previous search is 13M/s (the end of the previous episode, rollouts cut at once).
    from agent.search import types

    clock = [0.0]
    monkeypatch.setattr(types, "now", lambda: clock[0])
    done, calls = [0], []

    def run(n: int) -> None:
        calls.append(n)
        done[0] += n
        clock[0] += n / 175_000 + 5e-6  # + the call's own overhead

    deadline = 0.020
    rate = types.run_anytime(run, lambda: done[0], 1 << 62, deadline, 13e6)
    assert calls[0] == types.PROBE
    assert clock[0] <= deadline  # no chunk ran past the deadline
    assert done[0] > 0.8 * 175_000 * deadline  # and the budget was still used
    assert 50_000 < rate < 200_000  # the real rate (call overheads included), not the stale one


def test_tree_grows_past_its_capacity() -> None:
    m = make_model("cartpole", make_params("cartpole", {}))
    s = UCTSearch(m, SearchConfig(c=50), capacity=16)
    s.warm_up()  # the first call loads the compiled kernel (~0.2 s), which would eat the budget
    r = s.search(m.initial(np.random.default_rng(0)), 0, Budget(ms=30), seed=0)
    assert r.nodes > 16 and s.node_state.shape[0] >= r.nodes


def test_tree_memory_for_100k_iterations() -> None:
    m = make_model("cartpole", make_params("cartpole", {"gravity": "50"}))
    s = UCTSearch(m, SearchConfig(c=50))
    r = s.search(m.initial(np.random.default_rng(0)), 0, Budget(iterations=100_000), seed=0)
    assert r.iterations == 100_000
    assert s.tree_bytes < 200 * 2**20


def test_mcts_prefers_the_safe_action_on_the_lake(lake) -> None:
    # From the start, RIGHT, DOWN and UP risk the hole at 1; LEFT is the only safe move.
    r = make_search("frozenlake", lake.params).search(lake.initial(None), 0, Budget(iterations=5000), seed=0)
    assert int(np.nanargmax(r.values)) == 0


def test_reference_search_finds_the_path() -> None:
    # Deterministic lake: from the start only DOWN leads towards the goal (RIGHT is a hole).
    m = make_model("frozenlake", make_params("frozenlake", {}))
    r = ReferenceSearch(m, SearchConfig(c=1.0)).search(m.initial(None), 0, Budget(iterations=2000), seed=0)
    assert r.iterations == 2000 and int(np.nanargmax(r.values)) == 1
    assert r.values[2] == 0.0


def test_compiled_and_reference_search_agree_on_values() -> None:
    # Same algorithm, different random streams: root Ḡ agree statistically.
    m = make_model("cliffwalking", make_params("cliffwalking", {"p": "0.2"}))
    cfg = SearchConfig(c=1.0)
    fast = UCTSearch(m, cfg).search(m.initial(None), 0, Budget(iterations=4000), seed=0)
    ref = ReferenceSearch(m, cfg).search(m.initial(None), 0, Budget(iterations=4000), seed=0)
    assert np.nanargmax(fast.values) == np.nanargmax(ref.values)
    np.testing.assert_allclose(fast.values, ref.values, atol=0.05)


def test_mix_limits() -> None:
    q = np.array([1.0, 0.0, 0.5])
    g = np.array([0.0, 2.0, np.nan])
    assert np.argmax(mix(q, g, 0.0)) == 1
    assert np.argmax(mix(q, g, 1.0)) == 0
    assert mix(q, g, 0.5)[2] == -np.inf  # an untried action is never picked by the mix
    assert mix(q, g, 0.5)[0] == pytest.approx(0.5)


def test_choose_one_is_numpys_argmax_and_fallback() -> None:
    """The one-decision choice on a list equals numpy's argmax, with NaN, ±inf and ties, and its fallback."""
    rng = np.random.default_rng(0)
    pool = [np.nan, np.inf, -np.inf, 0.0, 1.0, 1.0, -2.5, 3.0]
    for _ in range(5000):
        n = int(rng.integers(1, 6))
        scores = np.array(rng.choice(pool, n))
        q = None if rng.random() < 0.5 else rng.normal(size=n)
        empty = not np.isfinite(scores).any()
        want = (int(np.argmax(q)) if q is not None else 0) if empty else int(np.argmax(scores))
        assert choose_one(scores, q) == (want, empty), (scores, q)
        assert choose(scores, q) == want


def test_pamcts_reduces_to_mcts_and_to_greedy_q(lake) -> None:
    q = TabularQ(make_model("frozenlake", make_params("frozenlake", {})))  # stale: the p = 1 lake
    state, budget = lake.initial(None), Budget(iterations=300)
    plain = Planner(make_search("frozenlake", lake.params)).decide(state, 0, budget, seed=5)
    at0 = Planner(make_search("frozenlake", lake.params), q, 0.0).decide(state, 0, budget, seed=5)
    at1 = Planner(make_search("frozenlake", lake.params), q, 1.0).decide(state, 0, budget, seed=5)
    assert at0.action == plain.action and np.array_equal(at0.g, plain.g)
    assert at0.action == int(np.nanargmax(plain.g))
    assert at1.action == int(np.argmax(q(state))) and at1.iterations == 0
    mid = Planner(make_search("frozenlake", lake.params), q, 0.5).decide(state, 0, budget, seed=5)
    assert mid.action == int(np.argmax(0.5 * q(state) + 0.5 * mid.g))


def test_alpha_is_validated() -> None:
    with pytest.raises(ParamError, match="alpha"):
        Planner(make_search("cliffwalking", make_params("cliffwalking", {})), None, 1.5)
    with pytest.raises(ParamError, match="Q source"):
        Planner(make_search("cliffwalking", make_params("cliffwalking", {})), None, 0.5)


def test_fallback_when_the_search_has_nothing(lake) -> None:
    q = TabularQ(lake)
    d = Planner(make_search("frozenlake", lake.params), q, 0.5).decide(lake.initial(None), 0,
                                                                       Budget(iterations=0), seed=0)
    assert d.fallback and d.action == int(np.argmax(q(lake.initial(None))))


def test_value_iteration_hand_computed() -> None:
    # Deterministic lake: from the start the shortest path to the goal takes 4 moves,
    # so V*(start) = γ^3 (reward 1 on the 4th move).
    m = make_model("frozenlake", make_params("frozenlake", {}))
    q = q_values(m.tables, m.max_steps, 0.99)
    assert q[0, 0].max() == pytest.approx(0.99**3)
    assert q[0, 0, 2] == 0.0  # RIGHT into the hole
    # Cliff p = 0: the 13-move path pays 0.88 at the 13th move
    c = make_model("cliffwalking", make_params("cliffwalking", {}))
    qc = q_values(c.tables, c.max_steps, 0.99)
    assert qc[0, 36].max() == pytest.approx(0.88 * 0.99**12)
    # With one step left the goal is out of reach
    assert q[m.max_steps - 1, 0].max() == 0.0


def test_value_iteration_matches_monte_carlo_play() -> None:
    m = make_model("frozenlake", make_params("frozenlake", {"p": "0.8"}))
    q = TabularQ(m)
    rng = np.random.default_rng(0)
    total = 0.0
    n = 3000
    for _ in range(n):
        s, g, disc = TabularState(0, 0), 0.0, 1.0
        while s.moves < m.max_steps:
            s, r, done = m.step(s, int(np.argmax(q(s))), rng)
            g += disc * r
            disc *= 0.99
            if done:
                break
        total += g
    assert total / n == pytest.approx(q.value(TabularState(0, 0)), abs=0.02)


def test_stale_q_rollout_policy_and_option() -> None:
    from agent.experiments.evaluate import EvalSpec, evaluate, stale_rollout_policy

    pol = stale_rollout_policy("cliffwalking", "stale-vi")
    np.testing.assert_allclose(pol.sum(axis=1), 1.0)
    assert int(np.argmax(pol[36])) == 0 and pol[36].max() == pytest.approx(0.85)  # UP from the start
    r = evaluate(EvalSpec("cliffwalking", {"p": "0.1"}, "mcts", iterations=50, episodes=3, rollout="stale-q",
                          q_source="stale-vi"), workers=1, progress=False)
    assert r["decisions"] > 0
    with pytest.raises(ParamError, match="rollout"):
        EvalSpec("cartpole", {}, "mcts", iterations=5, rollout="stale-q").validate()


def test_paper_rollout_policies() -> None:
    """The hand-written rollout policies of the paper's code: the cliff's is the stationary shortest path."""
    from agent.envs import make_model, make_params
    from agent.experiments.evaluate import EvalSpec, evaluate
    from agent.models.tabular import TabularState
    from agent.policies.paper_rollouts import paper_rollout_policy

    lake = paper_rollout_policy("frozenlake")
    np.testing.assert_allclose(lake.sum(axis=1), 1.0)
    np.testing.assert_allclose(lake[5], [0.25, 0.25, 0.33, 0.17])  # LEFT, DOWN, RIGHT, UP
    assert [int(np.argmax(lake[c])) for c in (0, 2, 3, 4, 7)] == [0, 2, 3, 1, 2]
    cliff = paper_rollout_policy("cliffwalking")
    np.testing.assert_allclose(cliff.sum(axis=1), 1.0)
    # Following it on the stationary cliff walks the 13-move path above the cliff and pays 0.88.
    model = make_model("cliffwalking", make_params("cliffwalking", {"p": "0"}))
    state, total, rng = model.initial(np.random.default_rng(0)), 0.0, np.random.default_rng(0)
    for _ in range(20):
        state, r, done = model.step(state, int(np.argmax(cliff[state.cell])), rng)
        total += r
        if done:
            break
    assert done and state.moves == 13 and total == pytest.approx(0.88)
    assert isinstance(state, TabularState)
    r = evaluate(EvalSpec("cliffwalking", {"p": "0.1"}, "mcts", iterations=50, episodes=3, rollout="paper"),
                 workers=1, progress=False)
    assert r["decisions"] > 0
    with pytest.raises(ParamError, match="rollout"):
        EvalSpec("cartpole", {}, "mcts", iterations=5, rollout="paper").validate()
    with pytest.raises(ParamError, match="rollout"):
        paper_rollout_policy("frozenlake", make_params("frozenlake", {"map": "SFF/FHF/FFG"}))
