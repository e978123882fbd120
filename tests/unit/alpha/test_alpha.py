"""α-selection: seeded, common random numbers, pruning, cancellation, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from agent.alpha import mixed_actions, not_worse, play, play_together, select_alpha
from agent.envs import make_model, make_params, make_search
from agent.experiments.evaluate import stale_q
from agent.models import ParamError
from agent.pamcts import Planner, choose_one, mix
from agent.search.types import Budget


@pytest.fixture(scope="module")
def lake_search():
    s = make_search("frozenlake", make_params("frozenlake", {"p": "19/30"}))
    s.warm_up()
    return s


def _bellman(env: str, p: str, leaf: str) -> Any:
    """The tabular preset's search (Bellman backups at its discount) with ``leaf``."""
    from agent.envs.spec import PATIENT_GAMMA
    from agent.search.dp import DEFAULT_C, BellmanSearch
    from agent.search.types import SearchConfig

    model = make_model(env, make_params(env, {"p": p}))
    return BellmanSearch(model, SearchConfig(c=DEFAULT_C, gamma=PATIENT_GAMMA), leaf=leaf)


def test_same_seed_same_sweep(lake_search) -> None:
    q = stale_q("frozenlake")
    a = select_alpha(lake_search, q, grid=[0, 0.5, 1], episodes=4, seed=3)
    b = select_alpha(lake_search, q, grid=[0, 0.5, 1], episodes=4, seed=3)
    assert a.alpha == b.alpha and a.scores == b.scores


def test_common_random_numbers(lake_search) -> None:
    # Two α that act identically (both greedy on a Q that dominates Ḡ) see identical episodes.
    q = stale_q("frozenlake")
    p1 = Planner(lake_search, q, 1.0)
    r1 = [play(p1, i, 7, 200, Budget(iterations=10)) for i in range(10)]
    r2 = [play(p1, i, 7, 200, Budget(iterations=10)) for i in range(10)]
    assert r1 == r2 and 0 < sum(r1) < 10  # the episodes differ from each other, not between runs


@pytest.mark.parametrize("env,sets", [("frozenlake", {"p": "19/30"}), ("cartpole", {"gravity": "50"})])
def test_shared_search_gives_the_unshared_numbers(env, sets) -> None:
    # One search per (state, step, seed) serves every α: the sweep's scores must be exactly those of
    # α played one by one on the plain search, and the sharing must actually happen.
    search = make_search(env, make_params(env, sets))
    q, grid = stale_q(env), [0.0, 0.5, 0.9, 1.0]
    res = select_alpha(search, q, grid=grid, iterations=10, episodes=3, horizon=60, seed=5, halving=False,
                       score="episodes")
    for a in grid:
        planner = Planner(search, q if a > 0 else None, a)
        alone = [play(planner, i, 5, 60, Budget(iterations=10)) for i in range(3)]
        assert res.scores[a] == pytest.approx(float(np.mean(alone)), abs=0.0), a
    assert res.shared > 0 and res.searches > 0


def test_branches_play_every_alpha_as_alone(lake_search) -> None:
    # Episodes played for every α at once (branches that split and merge) give each α's own returns,
    # with one search per branch and step, on episodes where the α part ways.
    q, grid, budget = stale_q("frozenlake"), [0.0, 0.3, 0.6, 0.9, 1.0], Budget(iterations=30)
    exact, bound = _bellman("frozenlake", "19/30", "discounted"), _bellman("frozenlake", "19/30", "bound")
    for search in (lake_search, exact, bound):
        memo: dict = {}
        for i in range(6):
            together, searches, reused = play_together(search, q, grid, i, 11, 200, budget, memo=memo)
            for a in grid:
                alone = play(Planner(search, q if a > 0 else None, a), i, 11, 200, budget)
                assert together[a] == alone, (i, a)
            assert searches > 0 and reused > 0
        assert bool(memo) == (hasattr(search, "seed_free") and search.seed_free(0, budget))


def test_mixed_actions_are_the_planners() -> None:
    rng = np.random.default_rng(0)
    grid = [0.0, 0.05, 0.5, 0.95, 1.0]
    for _ in range(200):
        q, g = rng.normal(size=4), rng.normal(size=4)
        g[rng.random(4) < 0.3] = np.nan
        want = [choose_one(mix(q if a > 0 else None, g, a), q if a > 0 else None)[0] for a in grid]
        assert mixed_actions(q, g, grid) == want
    assert mixed_actions(np.array([0.0, 2.0]), np.full(2, np.nan), [0.0, 0.5, 1.0]) == [0, 1, 1]


def test_seed_free_searches_return_the_same_values_for_every_seed() -> None:
    # The exact leaf at the search's own γ: the values at a (state, step) are the same for every seed, which
    # is what lets a sweep search each (state, step) once; another leaf is not seed-free.
    from agent.models.tabular import TabularState

    for env, p in (("frozenlake", "0.8"), ("cliffwalking", "0.2")):
        search = _bellman(env, p, "discounted")
        for budget in (Budget(iterations=search.n_actions), Budget(iterations=25)):
            for cell in range(search.model.tables.n_cells):
                for t in (0, 7, search.max_steps - 2):
                    assert search.seed_free(t, budget)
                    first = search.search(TabularState(cell, t), t, budget, seed=0).values
                    for seed in (1, 2, 3):
                        assert np.array_equal(search.search(TabularState(cell, t), t, budget, seed).values, first,
                                              equal_nan=True)
        assert not search.seed_free(0, Budget(iterations=search.n_actions - 1))
        assert not search.seed_free(0, Budget(ms=5.0))
    assert not _bellman("frozenlake", "0.8", "bound").seed_free(0, Budget(iterations=100))


def test_halving_prunes_and_keeps_the_best(lake_search) -> None:
    res = select_alpha(lake_search, stale_q("frozenlake"), episodes=4, seed=0)
    assert len(res.history[0]) == 21 and len(res.history[-1]) == 2
    assert res.alpha in res.history[-1]
    assert max(res.episodes.values()) > min(res.episodes.values())  # pruned α got fewer episodes


def test_racing_drops_only_clearly_worse_alpha() -> None:
    # Paired differences to the leader (1.0): 0.0 loses every episode, 0.5 ties on every episode
    # (both kept: a tie is no evidence), 0.25 loses one episode in eight (within 2 s.e.).
    one = [1.0] * 8
    returns = {0.0: [0.0] * 8, 0.25: [1.0] * 7 + [0.0], 0.5: list(one), 1.0: list(one)}
    assert not_worse([0.0, 0.25, 0.5, 1.0], returns, 2.0) == [0.25, 0.5, 1.0]
    zeros = {a: [0.0] * 8 for a in (0.0, 0.5, 1.0)}
    assert not_worse([0.0, 0.5, 1.0], zeros, 2.0) == [0.0, 0.5, 1.0]  # halving would drop one on the tie


def test_racing_sweep_doubles_episodes_and_stops_at_one_survivor(lake_search) -> None:
    q = stale_q("frozenlake")
    # At 2 iterations the search alone (α = 0) is far worse than the stale Q at p = 19/30.
    res = select_alpha(lake_search, q, grid=[0.0, 1.0], iterations=2, episodes=8, seed=0, racing=2.0,
                       max_episodes=128)
    assert res.alpha == 1.0 and res.history[-1] == [0.0, 1.0] and res.episodes[1.0] < 128
    assert res.episodes[0.0] == res.episodes[1.0] and res.episodes[1.0] in (8, 16, 32, 64)
    again = select_alpha(lake_search, q, grid=[0.0, 1.0], iterations=2, episodes=8, seed=0, racing=2.0,
                         max_episodes=128)
    assert again.scores == res.scores
    # Where nothing is clearly worse, every α plays up to max_episodes (8, 16, 20).
    flat = select_alpha(make_search("frozenlake", make_params("frozenlake", {})), q, grid=[0.5, 1.0],
                        iterations=5, episodes=8, seed=0, racing=2.0, max_episodes=20)
    assert flat.episodes == {0.5: 20, 1.0: 20} and flat.rounds == 3
    assert flat.tie and flat.tied == [0.5, 1.0] and flat.alpha == 0.5  # the lake's tie goes to the smaller α
    paper = select_alpha(make_search("frozenlake", make_params("frozenlake", {})), q, grid=[0.5, 1.0],
                         iterations=5, episodes=8, seed=0, racing=2.0, max_episodes=20, ties="best")
    assert paper.tie and paper.alpha == 1.0  # the paper's rule: the best mean, ties to the larger α
    with pytest.raises(ParamError, match="racing"):
        select_alpha(lake_search, q, racing=0.0)
    with pytest.raises(ParamError, match="max_episodes"):
        select_alpha(lake_search, q, episodes=8, racing=2.0, max_episodes=4)
    with pytest.raises(ParamError, match="racing"):
        select_alpha(lake_search, q, racing=2.0, halving=False)


def test_a_sweep_that_cannot_tell_alpha_apart_says_so() -> None:
    s = make_search("frozenlake", make_params("frozenlake", {}))
    res = select_alpha(s, stale_q("frozenlake"), grid=[0.0, 0.5, 1.0], episodes=4, seed=0)
    # every α wins every episode on the deterministic lake: a tie, reported, and the smallest α chosen
    assert set(res.scores.values()) == {1.0} and res.tie and res.tied == [0.0, 0.5, 1.0] and res.alpha == 0.0
    assert res.to_dict()["tie"] is True


def test_a_clearly_better_alpha_is_not_a_tie() -> None:
    returns = {0.0: [0.0, 1.0] * 8, 0.5: [1.0] * 16, 1.0: [1.0] * 15 + [0.0]}
    # 0.0 loses every other episode (clearly worse); 1.0 loses one in 16 (within 1 s.e.): 0.5 and 1.0 tie
    assert not_worse([0.0, 0.5, 1.0], returns) == [0.5, 1.0]


def test_cancel_and_time_budget(lake_search) -> None:
    q = stale_q("frozenlake")
    calls = []

    def cancelled() -> bool:
        calls.append(1)
        return len(calls) > 5

    res = select_alpha(lake_search, q, episodes=4, seed=0, cancelled=cancelled)
    # polled before each episode of the survivors (the first round's 4, one of the second's, then stop), and by
    # the result
    assert res.cancelled and len(calls) == 7 and sorted(set(res.episodes.values())) == [4, 5]
    with pytest.raises(ParamError, match="grid"):
        select_alpha(lake_search, q, grid=[1.5])


@pytest.mark.slow
def test_select_alpha_cli() -> None:
    p = subprocess.run([sys.executable, "-m", "agent.cli", "select-alpha", "--env", "cliffwalking", "--set", "p=0.1",
                        "--iterations", "10", "--grid", "0,0.5,1", "--sweep-episodes", "2", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["alpha"] in (0.0, 0.5, 1.0) and set(r["scores"]) == {"0.0", "0.5", "1.0"}
    assert r["iterations"] == 10 and np.isfinite(r["wall_s"])
    p = subprocess.run([sys.executable, "-m", "agent.cli", "select-alpha", "--env", "cliffwalking", "--set", "p=0.1",
                        "--iterations", "10", "--grid", "0,0.5,1", "--sweep-episodes", "2", "--racing", "2",
                        "--max-episodes", "4", "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["alpha"] in (0.0, 0.5, 1.0) and max(r["episodes"].values()) <= 4


# --- score="tables": every α scored exactly on the tabular model's tables ---------------------------


def _policy_value(tables, policy: np.ndarray, start: int, steps: int) -> float:
    """Expected undiscounted return of a stationary ``policy[cell, action]`` over ``steps`` moves, by a
    forward pass over the cell distribution (a different route from the sweep's backward induction)."""
    occ, total = {start: 1.0}, 0.0
    for t in range(steps):
        nxt: dict[int, float] = {}
        for c, pc in occ.items():
            for a in range(tables.n_actions):
                if policy[c, a] == 0.0:
                    continue
                for n, (p, r, done) in tables.distribution(c, a, moves=t).items():
                    total += pc * policy[c, a] * p * r
                    if not done:
                        nxt[n] = nxt.get(n, 0.0) + pc * policy[c, a] * p
        occ = nxt
    return total


@pytest.mark.parametrize("env,sets", [("frozenlake", {"p": "19/30"}), ("cliffwalking", {"p": "0.2"})])
def test_tables_score_of_a_fixed_policy_is_exact(env, sets) -> None:
    # α = 1 is greedy on Q (no search): its score is the exact value of that deterministic policy.
    from agent.models.tabular import TabularState

    s = make_search(env, make_params(env, sets))
    q = stale_q(env)
    res = select_alpha(s, q, grid=[1.0], score="tables")
    tb = s.model.tables
    greedy = np.zeros((tb.n_cells, tb.n_actions))
    greedy[np.arange(tb.n_cells), [int(np.argmax(q(TabularState(c, 0)))) for c in range(tb.n_cells)]] = 1.0
    assert res.scores[1.0] == pytest.approx(_policy_value(tb, greedy, tb.start, s.model.max_steps), abs=1e-12)
    assert res.searches == 0 and res.stderr[1.0] == pytest.approx(0.0, abs=1e-12) and res.score == "tables"


def test_tables_score_agrees_with_played_episodes(lake_search) -> None:
    # The expected return of the sampled action distribution against the mean of episodes played with
    # that α (fresh searches at every decision): equal up to both errors.
    q = stale_q("frozenlake")
    res = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", searches=64, seed=1)
    for a in (0.0, 0.5):
        played = [play(Planner(lake_search, q if a else None, a), i, 5, 200, Budget(iterations=10))
                  for i in range(600)]
        se = float(np.std(played, ddof=1) / np.sqrt(len(played)))
        assert abs(res.scores[a] - np.mean(played)) < 3 * np.hypot(se, res.stderr[a]), (a, res.scores[a])
        assert 0.0 < res.stderr[a] < 0.1


def test_tables_sweep_is_seeded_and_shares_its_searches(lake_search) -> None:
    q = stale_q("frozenlake")
    a = select_alpha(lake_search, q, grid=[0.0, 0.5, 1.0], iterations=10, score="tables", searches=8, seed=2)
    b = select_alpha(lake_search, q, grid=[0.0, 0.5, 1.0], iterations=10, score="tables", searches=8, seed=2)
    assert a.alpha == b.alpha and a.scores == b.scores and a.stderr == b.stderr
    c = select_alpha(lake_search, q, grid=[0.0, 0.5, 1.0], iterations=10, score="tables", searches=8, seed=3)
    assert c.scores != a.scores
    # one search per (cell, replicate), whatever the number of α; cells only those some α reaches
    fine = select_alpha(lake_search, q, grid=[0.05 * i for i in range(21)], iterations=10, score="tables",
                        searches=8, seed=2)
    assert a.searches == 8 * a.cells and fine.searches == 8 * fine.cells
    assert 1 <= a.cells <= fine.cells <= len(lake_search.model.tables.probs)
    assert set(a.episodes.values()) == {8} and a.rounds == 1
    # beyond JACKKNIFE_GROUPS searches a cell the jackknife leaves out groups of searches, not single ones
    from agent.alpha import JACKKNIFE_GROUPS

    many = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=5, score="tables",
                        searches=JACKKNIFE_GROUPS + 50, seed=2)
    few = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=5, score="tables", searches=8, seed=2)
    assert all(0.0 < many.stderr[x] < few.stderr[x] for x in (0.0, 0.5))


def test_tables_adaptive_first_round_is_the_one_round_sweep(lake_search) -> None:
    # searches=None: ROUND_SEARCHES at every reached cell first; where that settles every α, the result
    # is the one-round sweep at that many searches (the same seeds, the same jackknife groups)
    from agent.alpha import ROUND_SEARCHES

    q = stale_q("frozenlake")
    res = select_alpha(lake_search, q, grid=[0.0, 1.0], iterations=5, score="tables", tolerance=1.0)
    one = select_alpha(lake_search, q, grid=[0.0, 1.0], iterations=5, score="tables", searches=ROUND_SEARCHES)
    assert res.rounds == 1 and res.searches == ROUND_SEARCHES * res.cells
    assert res.scores == one.scores and res.stderr == one.stderr and res.alpha == one.alpha


def test_tables_adaptive_rounds_spend_searches_where_the_choice_is_open(lake_search) -> None:
    # tolerance 0: every α not clearly worse than the leader stays open, so rounds go on up to the
    # one-round default's total; the extra searches go to some cells, not evenly to all
    from agent.alpha import MIN_SEARCHES, ROUND_SEARCHES, SEARCH_TOTAL, reachable

    q = stale_q("frozenlake")
    n = len(reachable(lake_search.model.tables, lake_search.model.tables.start))
    cap = n * max(MIN_SEARCHES, -(-SEARCH_TOTAL // n))
    first = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", searches=ROUND_SEARCHES,
                         seed=4)
    res = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", tolerance=0.0, seed=4)
    assert res.rounds > 1 and len(res.history) == res.rounds
    assert first.searches < res.searches <= cap
    assert max(res.episodes.values()) > res.searches / res.cells  # uneven: more where it matters
    assert res.stderr[0.0] < first.stderr[0.0]
    again = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", tolerance=0.0, seed=4)
    assert again.scores == res.scores and again.searches == res.searches  # seeded
    # a looser tolerance stops no later
    loose = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", tolerance=0.05, seed=4)
    assert loose.searches <= res.searches


@pytest.mark.slow
def test_tables_adaptive_rounds_find_the_cliff_cell_one_round_misses() -> None:
    # the Cliff at p = 0.2, 1000 iterations: one round of 16 searches a cell leaves α = 0 (the best, 0.365
    # over the grid's 100 episodes) far below α = 0.05 with a huge s.e.; the adaptive second round spends
    # its searches at the cell behind that error and picks α = 0
    from agent.alpha import ROUND_SEARCHES

    s = make_search("cliffwalking", make_params("cliffwalking", {"p": "0.2"}))
    q = stale_q("cliffwalking")
    one = select_alpha(s, q, iterations=1000, score="tables", searches=ROUND_SEARCHES)
    res = select_alpha(s, q, iterations=1000, score="tables")
    assert one.alpha > 0.0 and one.stderr[0.0] > 0.05
    assert res.alpha == 0.0 and res.rounds > 1 and max(res.episodes.values()) >= 8 * ROUND_SEARCHES
    assert res.scores[0.0] > max(res.scores[a] for a in res.scores if a > 0) + 2 * res.stderr[0.0]


def test_tables_adaptive_rounds_stop_on_cancel_between_groups(lake_search) -> None:
    # cancel is polled before every cell's first searches and between groups of ROUND_SEARCHES
    from agent.alpha import ROUND_SEARCHES

    q = stale_q("frozenlake")
    first = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", searches=ROUND_SEARCHES,
                         seed=4)
    calls = 0

    def cancel() -> bool:
        nonlocal calls
        calls += 1
        return calls > first.cells + 1  # the first round, then one group of the second

    res = select_alpha(lake_search, q, grid=[0.0, 0.5], iterations=10, score="tables", tolerance=0.0, seed=4,
                       cancelled=cancel)
    assert res.cancelled and res.searches == first.searches + ROUND_SEARCHES


def test_tables_ties_go_to_alpha_one_or_the_middle_of_the_plateau() -> None:
    from agent.alpha import _plateau_pick

    grid = [round(0.05 * i, 2) for i in range(21)]
    flat = np.full(21, 0.5)
    assert grid[_plateau_pick(grid, flat)] == 1.0  # α = 1 tied: its value is exact
    est = np.full(21, 0.2)
    est[1:13] = 0.83  # α = 0.05 … 0.6 tied, as few searches left FrozenLake p = 1/3 at 500 iterations
    assert grid[_plateau_pick(grid, est)] == 0.35
    est[15:18] = 0.83 + 1e-14  # a shorter run, tied to rounding: the longer one wins
    assert grid[_plateau_pick(grid, est)] == 0.35
    est[19] = 0.9  # a single best α
    assert grid[_plateau_pick(grid, est)] == 0.95


def test_tables_selection_stationary_and_slippery() -> None:
    # the two checks, on the tables: α = 1 on the stationary lake, α near 0 at p = 1/3
    q = stale_q("frozenlake")
    s = make_search("frozenlake", make_params("frozenlake", {}))
    res = select_alpha(s, q, iterations=25, score="tables")
    assert res.alpha == 1.0 and res.scores[1.0] == pytest.approx(1.0)
    s = make_search("frozenlake", make_params("frozenlake", {"p": "1/3"}))
    res = select_alpha(s, q, iterations=100, score="tables")
    assert res.alpha <= 0.3 and res.scores[res.alpha] > res.scores[1.0] + 0.1


def test_tables_from_a_start_state(lake_search) -> None:
    # the daemon sweeps from the current (state, step): fewer steps left can only lower the value
    from agent.models.tabular import TabularState

    q = stale_q("frozenlake")
    start = lake_search.model.tables.start
    full = select_alpha(lake_search, q, grid=[1.0], score="tables")
    late = select_alpha(lake_search, q, grid=[1.0], score="tables", start=(TabularState(start, 195), 195))
    assert 0.0 <= late.scores[1.0] < full.scores[1.0]
    short = select_alpha(lake_search, q, grid=[1.0], score="tables", horizon=5)
    assert short.scores[1.0] == late.scores[1.0]  # 5 moves either way


def test_tables_errors_and_time_budget(lake_search) -> None:
    q = stale_q("frozenlake")
    cart = make_search("cartpole", make_params("cartpole", {}))
    with pytest.raises(ParamError, match="score"):
        select_alpha(cart, q, score="tables")
    with pytest.raises(ParamError, match="score"):
        select_alpha(cart, q, score="exact")
    with pytest.raises(ParamError, match="score"):
        select_alpha(lake_search, q, score="bogus")
    with pytest.raises(ParamError, match="racing"):
        select_alpha(lake_search, q, score="tables", racing=2.0)
    with pytest.raises(ParamError, match="searches"):
        select_alpha(lake_search, q, score="tables", searches=1)
    with pytest.raises(ParamError, match="tolerance"):
        select_alpha(lake_search, q, score="tables", tolerance=-0.1)
    with pytest.raises(ParamError, match="time_budget_s"):
        select_alpha(lake_search, q, score="tables", time_budget_s=0.0)
    # auto: tables on a tabular model, the margin on CartPole's (it has one), episodes elsewhere
    assert select_alpha(lake_search, q, grid=[0.0, 1.0], iterations=5, score="auto", searches=4).score == "tables"
    res = select_alpha(cart, stale_q("cartpole"), grid=[0.0, 1.0], iterations=2, episodes=1, horizon=3,
                       score="auto")
    assert res.score == "margin"


@pytest.mark.slow
def test_select_alpha_cli_tables() -> None:
    # The paper's search samples a policy per cell; the default (seed-free) search's policy is known exactly
    base = [sys.executable, "-m", "agent.cli", "select-alpha", "--env", "cliffwalking", "--set", "p=0.1",
            "--iterations", "10", "--grid", "0,0.5,1", "--score", "tables", "--json"]
    p = subprocess.run(base + ["--backup", "mean", "--searches", "4"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["score"] == "tables" and r["searches"] == 4 * r["cells"] and set(r["episodes"].values()) == {4}
    p = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["score"] == "exact" and r["searches"] == 0 and r["cells"] == 48 and set(r["stderr"].values()) == {0.0}
    p = subprocess.run([sys.executable, "-m", "agent.cli", "select-alpha", "--env", "cartpole", "--score", "tables"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "score" in p.stderr and "tabular" in p.stderr


def test_exact_values_are_the_searchs() -> None:
    # What the exact sweep reads for every cell at once is what a search at that cell and step returns.
    from agent.models.tabular import TabularState

    for env, p in (("frozenlake", "0.8"), ("cliffwalking", "0.2")):
        search = _bellman(env, p, "discounted")
        for t in (0, 5, search.max_steps - 1):
            table = search.exact_values(t)
            for cell in range(search.model.tables.n_cells):
                got = search.search(TabularState(cell, t), t, Budget(iterations=25), seed=cell).values
                assert np.array_equal(got, table[cell]), (env, t, cell)


def _planner_value(search: Any, q: Any, alpha: float, max_steps: int) -> float:
    """The expected return of PA-MCTS with ``alpha`` from the start, by asking its planner at every cell and
    step (an independent, slow evaluation)."""
    from agent.models.tabular import TabularState

    tb = search.model.tables
    planner = Planner(search, q if alpha > 0 else None, alpha)
    v = np.zeros(tb.n_cells)
    for t in range(max_steps - 1, -1, -1):
        new = np.zeros(tb.n_cells)
        for c in range(tb.n_cells):
            a = planner.decide(TabularState(c, t), t, Budget(iterations=25), seed=c + 7 * t).action
            for k in range(tb.probs.shape[2]):
                later = 0.0 if tb.done[c, a, k] else v[tb.nxt[c, a, k]]
                new[c] += tb.probs[c, a, k] * (tb.rbase[c, a, k] + tb.rstep[c, a, k] * (t + 1) + later)
        v = new
    return float(v[tb.start])


def test_the_exact_sweep_scores_each_alpha_by_its_planners_expected_return() -> None:
    from agent.envs import get
    from agent.envs.builtin import NAMED_MAPS
    from agent.envs.spec import PATIENT_GAMMA
    from agent.search.dp import DEFAULT_C, BellmanSearch
    from agent.search.types import SearchConfig

    params = make_params("frozenlake", {"map": "/".join(NAMED_MAPS["4x4"]), "p": "0.8"})
    model = get("frozenlake").make_model(params, 30)
    search = BellmanSearch(model, SearchConfig(c=DEFAULT_C, gamma=PATIENT_GAMMA), leaf="discounted")
    q = stale_q("frozenlake", "stale-vi", params=params)
    grid = [0.0, 0.5, 0.9, 1.0]
    res = select_alpha(search, q, grid=grid, score="exact", horizon=10**6, seed=3)
    assert res.score == "exact" and res.searches == 0 and set(res.stderr.values()) == {0.0}
    for a in grid:
        assert res.scores[a] == pytest.approx(_planner_value(search, q, a, 30), abs=1e-12), a
    assert res.alpha == min(res.tied) and res.scores[res.alpha] == max(res.scores.values())
    again = select_alpha(search, q, grid=grid, score="exact", horizon=10**6, seed=4)
    assert again.scores == res.scores and again.alpha == res.alpha  # nothing random is left


def test_exact_falls_back_to_episodes_where_the_search_is_not_seed_free() -> None:
    q = stale_q("frozenlake", "stale-vi")
    res = select_alpha(_bellman("frozenlake", "0.8", "bound"), q, grid=[0.0, 1.0], score="exact", episodes=2,
                       iterations=10)
    assert res.score == "episodes" and res.searches > 0
    raced = select_alpha(_bellman("frozenlake", "0.8", "discounted"), q, grid=[0.0, 1.0], score="exact",
                         episodes=2, iterations=10, racing=2.0, max_episodes=4)
    assert raced.score == "episodes"  # racing prunes simulated episodes
