"""Bellman-backup tabular search (``--backup bellman``): exact backups, budgets, quality and wiring."""

from __future__ import annotations

import time

import numpy as np
import pytest

from agent.cli import build_parser
from agent.cli.common import eval_spec as _spec
from agent.envs import make_model, make_params, make_search
from agent.envs.spec import PATIENT_GAMMA
from agent.experiments.evaluate import EvalSpec, build_planner, evaluate
from agent.models import ParamError
from agent.models.tabular import TabularModel, TabularState
from agent.policies.optimal import q_values
from agent.search.dp import DEFAULT_C, BellmanSearch, determinization_bound
from agent.search.types import Budget, SearchConfig
from agent.search.uct import UCTSearch


def _model(env: str, p: str) -> TabularModel:
    return make_model(env, make_params(env, {"p": p}))


@pytest.fixture(scope="module")
def lake() -> TabularModel:
    return _model("frozenlake", "1/3")


@pytest.fixture(scope="module")
def lake_search(lake: TabularModel) -> BellmanSearch:
    s = BellmanSearch(lake, SearchConfig(c=DEFAULT_C))
    s.warm_up()
    return s


def test_same_seed_same_result(lake: TabularModel, lake_search: BellmanSearch) -> None:
    state = lake.initial(None)
    a = lake_search.search(state, 0, Budget(iterations=300), seed=3)
    b = lake_search.search(state, 0, Budget(iterations=300), seed=3)
    c = lake_search.search(state, 0, Budget(iterations=300), seed=4)
    assert a.iterations == 300 and a.visits.sum() == 300
    np.testing.assert_array_equal(a.visits, b.visits)
    np.testing.assert_array_equal(a.values, b.values)
    assert a.nodes == b.nodes and a.model_steps == b.model_steps
    assert not np.array_equal(a.values, c.values)


def test_untried_root_actions_are_nan(lake: TabularModel, lake_search: BellmanSearch) -> None:
    r = lake_search.search(lake.initial(None), 0, Budget(iterations=1), seed=0)
    assert r.visits.sum() == 1 and np.isnan(r.values).sum() == lake.n_actions - 1
    over = lake_search.search(TabularState(0, lake.max_steps), lake.max_steps, Budget(iterations=10), seed=0)
    assert over.iterations == 0 and np.isnan(over.values).all()


@pytest.mark.parametrize("env", ["frozenlake", "cliffwalking"])
def test_time_budget_returns_by_its_deadline(env: str) -> None:
    m = _model(env, "1/3" if env == "frozenlake" else "0.3")
    s = BellmanSearch(m, SearchConfig(c=DEFAULT_C))
    s.warm_up()
    for budget_ms in (1.0, 5.0):
        t0 = time.perf_counter()
        r = s.search(m.initial(None), 0, Budget(ms=budget_ms), seed=1)
        wall = (time.perf_counter() - t0) * 1e3
        assert r.iterations > 0 and np.isfinite(r.values).any()
        assert wall < budget_ms + 15.0  # generous slack: this machine is shared
    # a deadline already passed: no trial, no exception
    r = s.search(m.initial(None), 0, Budget(ms=5.0), seed=1, deadline=time.perf_counter())
    assert r.iterations == 0


@pytest.mark.parametrize(("env", "p", "cell"), [("frozenlake", "1/3", 7), ("frozenlake", "19/30", 5),
                                                ("cliffwalking", "0.3", 35), ("cliffwalking", "0.1", 35)])
def test_one_step_before_the_limit_values_are_exact(env: str, p: str, cell: int) -> None:
    """Next to the goal at the last step only the immediate reward counts: Q is exact after one try each."""
    m = _model(env, p)
    t = m.max_steps - 1
    s = BellmanSearch(m, SearchConfig(c=DEFAULT_C))
    r = s.search(TabularState(cell, t), t, Budget(iterations=m.n_actions), seed=0)
    exact = q_values(m.tables, m.max_steps)[t, cell]
    assert (r.visits == 1).all()
    np.testing.assert_allclose(r.values, exact, rtol=0, atol=1e-12)
    assert exact.max() > 0  # the goal is one step away


@pytest.mark.parametrize(("env", "p", "cell", "left"), [("frozenlake", "1/3", 7, 3), ("frozenlake", "1/3", 4, 6),
                                                        ("cliffwalking", "0.3", 35, 4),
                                                        ("cliffwalking", "0.2", 22, 12)])
def test_values_converge_to_the_exact_q_near_the_limit(env: str, p: str, cell: int, left: int) -> None:
    """With every action kept in play (c = 1), trials sweep the small graph and the backups become exact."""
    m = _model(env, p)
    t = m.max_steps - left
    s = BellmanSearch(m, SearchConfig(c=1.0))
    r = s.search(TabularState(cell, t), t, Budget(iterations=20_000), seed=2)
    np.testing.assert_allclose(r.values, q_values(m.tables, m.max_steps)[t, cell], rtol=0, atol=1e-9)


def test_deterministic_model_is_exact_at_once() -> None:
    """On the Cliff with p = 0 the determinization bound is the exact value, so the root Q is too."""
    m = _model("cliffwalking", "0")
    q = q_values(m.tables, m.max_steps)
    s = BellmanSearch(m, SearchConfig(c=DEFAULT_C))
    for cell, t in ((36, 0), (24, 5), (34, 50), (35, 99)):
        r = s.search(TabularState(cell, t), t, Budget(iterations=m.n_actions), seed=1)
        np.testing.assert_allclose(r.values, q[t, cell], rtol=0, atol=1e-12)


@pytest.mark.parametrize(("env", "p"), [("frozenlake", "1/3"), ("cliffwalking", "0.3")])
def test_determinization_bound_is_admissible(env: str, p: str) -> None:
    m = _model(env, p)
    h = determinization_bound(m.tables.probs, m.tables.nxt, m.tables.rbase, m.tables.rstep, m.tables.done,
                              m.max_steps, 0.99)
    v = q_values(m.tables, m.max_steps).max(axis=2)
    assert (h >= v - 1e-12).all()
    assert h[m.max_steps].max() == 0.0


def test_quality_far_above_the_faithful_search() -> None:
    """FrozenLake p = 1/3 at 100 iterations: the averaged-rollout UCT succeeds ~0.3 of the time, this ~1.0."""
    res = evaluate(EvalSpec(env="frozenlake", sets={"p": "1/3"}, method="mcts", iterations=100, episodes=30,
                            seed=5, backup="bellman"), workers=1, progress=False)
    assert res["mean_return"] >= 0.9


def test_bad_backup_names_the_field() -> None:
    with pytest.raises(ParamError) as e:
        EvalSpec(env="frozenlake", iterations=10, backup="max").validate()
    assert e.value.field == "backup" and "mean, bellman" in str(e.value)
    with pytest.raises(ParamError) as e:
        EvalSpec(env="cartpole", iterations=10, backup="bellman").validate()
    assert e.value.field == "backup"
    with pytest.raises(ParamError) as e:
        EvalSpec(env="cliffwalking", iterations=10, backup="bellman", share="cell").validate()
    assert e.value.field == "share"


def test_wiring_keeps_the_default_and_mixes_with_q() -> None:
    assert EvalSpec(env="frozenlake").backup is None  # left out: the preset's
    best = build_planner(EvalSpec(env="frozenlake", method="mcts", iterations=10)).search
    assert type(best) is BellmanSearch and best.leaf == "discounted" and best.reuse
    assert type(build_planner(EvalSpec(env="frozenlake", method="mcts", iterations=10, preset="paper")).search) \
        is UCTSearch
    assert type(make_search("frozenlake", make_params("frozenlake", {}))) is UCTSearch
    args = build_parser().parse_args(["evaluate", "--env", "cliffwalking", "--set", "p=0.2", "--method", "pamcts",
                                      "--alpha", "0.5", "--q", "stale-vi", "--iterations", "50", "--backup", "bellman"])
    spec = _spec(args)
    assert spec.backup == "bellman"
    planner = build_planner(spec)
    assert isinstance(planner.search, BellmanSearch) and planner.search.config.c == DEFAULT_C
    m = planner.search.model
    d = planner.decide(m.initial(None), 0, spec.budget(), seed=0)
    assert d.iterations == 50 and d.q is not None and 0 <= d.action < m.n_actions
    # left out, the backup is the env's preset's: Bellman with graph reuse on a tabular env, the paper's with --paper
    best = _spec(build_parser().parse_args(["bench", "--env", "frozenlake", "--iterations", "5", "--alpha", "0.5"]))
    c = best.choice()
    assert (c.backup, c.reuse, c.gamma, c.leaf) == ("bellman", True, PATIENT_GAMMA, "discounted")
    paper = _spec(build_parser().parse_args(["bench", "--env", "frozenlake", "--iterations", "5", "--alpha", "0.5",
                                             "--paper"]))
    c = paper.choice()
    assert (c.backup, c.reuse, c.gamma) == ("mean", False, None)


def test_graph_reuse_keeps_the_episode_graph_and_resets_at_a_new_episode() -> None:
    """``reuse=True``: a later step of the same episode starts from the graph the earlier decisions built."""
    m = _model("cliffwalking", "0.3")
    fresh, keep = BellmanSearch(m, SearchConfig(c=DEFAULT_C)), BellmanSearch(m, SearchConfig(c=DEFAULT_C), reuse=True)
    start = m.initial(None)
    for s in (fresh, keep):  # the same first decision: nothing to reuse yet
        first = s.search(start, 0, Budget(iterations=200), seed=1)
        assert first.visits.sum() == 200
    up = TabularState(24, 1)  # the cell above the start, one step later: visited by the first search's trials
    a = fresh.search(up, 1, Budget(iterations=50), seed=2)
    b = keep.search(up, 1, Budget(iterations=50), seed=2)
    assert a.visits.sum() == 50 and a.iterations == b.iterations == 50
    assert b.visits.sum() > 50  # the first decision's trials through (24, 1) count too
    assert b.nodes < a.nodes  # nodes already in the graph are not created again
    # A step not after the previous one is a new episode: the same numbers as a fresh search.
    c = keep.search(start, 0, Budget(iterations=200), seed=1)
    np.testing.assert_array_equal(c.visits, first.visits)
    np.testing.assert_array_equal(c.values, first.values)


@pytest.mark.slow
def test_graph_reuse_reaches_the_optimum_where_a_fresh_graph_does_not() -> None:
    """Cliff p = 0.3, MCTS at 100 iterations, 500 held-out episodes: 91 % of the optimum fresh, 100 % with reuse."""
    base = dict(env="cliffwalking", sets={"p": "0.3"}, method="mcts", iterations=100, episodes=500, seed=7,
                backup="bellman", gamma=1.0, leaf="bound")
    fresh = evaluate(EvalSpec(**base, reuse=False), workers=1, progress=False)
    keep = evaluate(EvalSpec(**base, reuse=True), workers=1, progress=False)
    assert keep["mean_return"] >= 0.95 * keep["optimal_value"]
    assert keep["mean_return"] > fresh["mean_return"]


def test_graph_reuse_is_validated_and_never_shared() -> None:
    from agent.alpha import play_together
    from agent.search.types import Budget

    with pytest.raises(ParamError) as e:
        EvalSpec(env="frozenlake", iterations=10, reuse=True, backup="mean").validate()
    assert e.value.field == "reuse" and "bellman" in str(e.value)
    args = build_parser().parse_args(["evaluate", "--env", "cliffwalking", "--method", "mcts", "--iterations", "5",
                                      "--backup", "bellman", "--reuse"])
    planner = build_planner(_spec(args))
    assert planner.search.reuse
    with pytest.raises(ValueError, match="reuse"):
        play_together(planner.search, None, [0.0, 0.5], 0, 0, 10, Budget(iterations=5))


def test_the_warm_up_leaves_no_graph_for_the_first_decision() -> None:
    """A warmed-up search with graph reuse decides a mid-episode state as a new search does (a re-bound or
    freshly built search joins an episode under way)."""
    m = _model("frozenlake", "0.8")
    warm, cold = BellmanSearch(m, SearchConfig(c=DEFAULT_C), reuse=True, leaf="discounted"), \
        BellmanSearch(m, SearchConfig(c=DEFAULT_C), reuse=True, leaf="discounted")
    warm.warm_up()
    state = TabularState(3, 5)
    a, b = warm.search(state, 5, Budget(iterations=40), seed=3), cold.search(state, 5, Budget(iterations=40), seed=3)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.visits, b.visits)


def test_more_iterations_change_no_decision_of_the_default_search() -> None:
    """The tabular preset's leaf is the exact value of its own backups: on a generated slippery map every
    (cell, step) gets the same action at 10 and at 1,000 iterations, and the values agree to rounding."""
    from gymnasium.envs.toy_text.frozen_lake import generate_random_map

    from agent.envs import get
    from agent.planner import build_search, choose_search
    from agent.search.types import Budget

    spec = get("frozenlake")
    params = spec.make_params({"map": "/".join(generate_random_map(6, seed=5)), "p": "0.6"})
    search = build_search(spec, params, choose_search(spec), max_steps=40)
    fresh = search.fresh()
    tb = fresh.model.tables
    for t in (0, 17, 39):
        for cell in range(tb.n_cells):
            if tb.done[cell].all():
                continue
            few = fresh.search(TabularState(cell, t), t, Budget(iterations=10), seed=1).values
            many = fresh.search(TabularState(cell, t), t, Budget(iterations=1000), seed=2).values
            np.testing.assert_allclose(few, many, atol=1e-9)
            assert int(np.argmax(few)) == int(np.argmax(many))


# -- the exact leaf on unrolled tables ----------------------------------------------------------------------


def _drifting_lake(t_now: int = 3):
    """FrozenLake 4x4 whose intended-move p falls 0.05 a step, unrolled from step ``t_now`` on (earlier steps
    repeat step ``t_now``'s tables, as the NS-Gym agent builds them)."""
    from agent.models.frozenlake import FrozenLakeParams, make_model
    from agent.models.unrolled import unrolled_model

    base = make_model(FrozenLakeParams.from_p(1.0, desc=("SFFF", "FHFH", "FFFH", "HFFG")))
    steps = [make_model(FrozenLakeParams.from_p(max(0.0, 0.9 - 0.05 * j), desc=base.params.desc)).tables
             for j in range(base.max_steps - t_now)]
    return unrolled_model(base, [steps[0]] * t_now + steps)


def test_the_unrolled_exact_leaf_is_the_full_passes_diagonal() -> None:
    from agent.search.leaves import discounted_values, unrolled_discounted_values

    model = _drifting_lake()
    tb, n = model.tables, model.step_cells
    full = discounted_values(tb.probs, tb.nxt, tb.rbase, tb.rstep, tb.done, model.max_steps, 0.995)
    diag = unrolled_discounted_values(tb.probs, tb.nxt, tb.rbase, tb.rstep, tb.done, model.max_steps, 0.995, n)
    for t in range(model.max_steps):
        cells = slice(n * t, n * (t + 1))
        np.testing.assert_allclose(diag[t, cells], full[t, cells], rtol=0, atol=1e-12)
    assert diag[:, n * 5:].any() and not diag[4, n * 5:].any()  # only the diagonal is filled


def test_a_search_on_unrolled_tables_with_the_exact_leaf_decides_as_the_exact_values() -> None:
    from agent.models.unrolled import unrolled_state
    from agent.search.dp import BellmanSearch

    model = _drifting_lake()
    search = BellmanSearch(model, SearchConfig(gamma=0.995), leaf="discounted")
    state = unrolled_state(TabularState(4, 3), model.step_cells)
    exact = search.exact_values(3)[state.cell]
    for its in (4, 100, 1000):  # the root tries every action once first
        out = search.search(state, 3, Budget(iterations=its), seed=0)
        np.testing.assert_allclose(out.values, exact, rtol=0, atol=1e-9)  # every root value exact at once
