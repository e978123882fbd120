"""The compiled UCT over models given as numba functions (agent.search.compiled)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

from agent.envs import get
from agent.models.compiled import CompiledModel, Dynamics
from agent.pamcts import Planner
from agent.policies.stale import stale_q
from agent.search.compiled import CompiledUCT
from agent.search.types import Budget, SearchConfig


@njit(cache=True)
def _walk_step(fp, s, a, out):
    """A 1-d walk: action 1 moves right by fp[0], 0 left; +1 at position >= 3 (and the episode ends)."""
    out[0] = s[0] + (fp[0] if a == 1 else -fp[0])
    done = out[0] >= 3.0
    return (1.0 if done else 0.0), done


@njit(cache=True)
def _noisy_step(fp, s, a, out):
    """The walk, with the move replaced by its opposite with probability fp[1]."""
    move = fp[0] if a == 1 else -fp[0]
    if np.random.random() < fp[1]:
        move = -move
    out[0] = s[0] + move
    done = out[0] >= 3.0
    return (1.0 if done else 0.0), done


def _walk(step=_walk_step, deterministic=True, fp=(1.0, 0.0)) -> CompiledModel:
    dyn = Dynamics(name="walk", step=step, initial=lambda fp, rng: np.zeros(1), dim=1, n_actions=2, max_steps=20,
                   deterministic=deterministic)
    return CompiledModel(dyn, None, np.array(fp))


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_the_search_finds_the_rewarding_direction() -> None:
    res = CompiledUCT(_walk(), SearchConfig(c=0.5, max_depth=10)).search((0.0,), 0, Budget(iterations=300), seed=1)
    assert res.values[1] > res.values[0] and res.visits[1] > res.visits[0]
    assert res.model_steps > 0 and res.nodes > 1


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_stochastic_model_is_searched_open_loop_and_seeded() -> None:
    model = _walk(_noisy_step, deterministic=False, fp=(1.0, 0.2))
    a = CompiledUCT(model, SearchConfig(c=0.5, max_depth=10)).search((0.0,), 0, Budget(iterations=400), seed=3)
    b = CompiledUCT(model, SearchConfig(c=0.5, max_depth=10)).search((0.0,), 0, Budget(iterations=400), seed=3)
    assert np.array_equal(a.values, b.values, equal_nan=True) and a.values[1] > a.values[0]
    nxt, _, _ = model.step((0.0,), 1, np.random.default_rng(0))
    assert nxt[0] in (1.0, -1.0)


def test_a_python_function_is_refused_naming_the_field() -> None:
    from agent.models.base import ParamError

    with pytest.raises(ParamError, match="step"):
        Dynamics(name="x", step=lambda fp, s, a, out: (0.0, False), initial=lambda fp, rng: [0.0], dim=1,
                 n_actions=2, max_steps=5)


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_bootstrapped_leaf_is_the_reward_plus_the_discounted_stale_value() -> None:
    """Depth 1, no rollout: Ḡ(s, a) = r + γ max_a' Q_stale(s'_a, a') exactly."""
    spec = get("acrobot")
    params = spec.make_params({"link_mass_2": "2"})
    model = spec.make_model(params)
    q = stale_q("acrobot", "dqn", None, params)
    search = spec.search_on(model, dataclasses.replace(spec.search_config, max_depth=1, rollout_depth=0, repeat=1))
    planner = Planner(search, q, 0.0)  # the planner binds the stale Q at every α
    assert search.has_q
    state = model.initial(np.random.default_rng(3))
    d = planner.decide(state, 0, Budget(iterations=30), seed=1)
    want = []
    for a in range(3):
        nxt, r, _ = model.step(state, a, None)
        want.append(r + spec.search_config.gamma * q(nxt).max())
    np.testing.assert_allclose(d.g, want, rtol=0, atol=1e-9)


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_held_action_is_one_edge_of_repeat_steps() -> None:
    """repeat=3, depth 3, no rollout: Ḡ(s, a) is the reward of a held for 3 steps (the walk's goal at 3)."""
    cfg = SearchConfig(c=0.5, max_depth=3, repeat=3, leaf="zero", gamma=0.9)
    res = CompiledUCT(_walk(), cfg).search((0.0,), 0, Budget(iterations=10), seed=0)
    assert res.values[1] == pytest.approx(0.9**2) and res.values[0] == 0.0
    assert res.max_depth == 1 and res.model_steps == 6


@njit(cache=True)
def _walk_step_x1000(fp, s, a, out):
    r, done = _walk_step(fp, s, a, out)
    return 1000.0 * r, done


@pytest.mark.slow  # compiles the search for another model (seconds)
@pytest.mark.parametrize("selection,same", [("ucb1-normalized", True), ("ucb1-siblings", True), ("ucb1", False)])
def test_normalized_selection_does_not_depend_on_the_reward_scale(selection, same) -> None:
    cfg = SearchConfig(c=0.5, max_depth=10, selection=selection)
    a = CompiledUCT(_walk(), cfg).search((0.0,), 0, Budget(iterations=200), seed=4)
    b = CompiledUCT(_walk(_walk_step_x1000), cfg).search((0.0,), 0, Budget(iterations=200), seed=4)
    assert np.array_equal(a.visits, b.visits) == same


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_without_a_stale_q_the_leaf_is_a_full_rollout() -> None:
    spec = get("mountaincar")
    search = spec.make_search()
    assert search.takes_value and not search.has_q
    res = search.search(search.model.initial(None), 0, Budget(iterations=20), seed=0)
    assert res.model_steps > 20 * 50  # rollouts to the search depth, not rollout_depth


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_users_compiled_spec_plays_through_evaluate_in_spawned_workers(user_envs) -> None:
    from agent.experiments.evaluate import EvalSpec, evaluate

    out = evaluate(EvalSpec(env="walk", method="mcts", sets={"stride": "1.5"}, iterations=50, episodes=4, seed=0),
                   workers=2, progress=False)
    assert out["mean_return"] == 1.0  # two strides of 1.5 reach the goal in every episode


def _mountaincar_search(**changes):
    spec = get("mountaincar")
    params = spec.make_params({"force": "0.0015"})
    search = spec.search_on(spec.make_model(params), dataclasses.replace(spec.search_config, **changes))
    Planner(search, stale_q("mountaincar", "dqn", None, params), 0.5)  # binds the stale Q
    assert search.has_q
    return search, search.model.initial(np.random.default_rng(5))


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_greedy_rollout_of_a_deterministic_model_is_run_once_a_node() -> None:
    """ε = 0 greedy rollouts on a deterministic model: once the capped tree is whole (1 + 3 + 9 nodes), more
    iterations take no model step and back up the values kept at the leaves; ε > 0 rolls out again."""
    search, state = _mountaincar_search(rollout="greedy", epsilon=0.0, tree_depth=2)
    small = search.search(state, 0, Budget(iterations=200), seed=2)
    large = search.search(state, 0, Budget(iterations=2000), seed=2)
    assert small.nodes == large.nodes == 13 and large.model_steps == small.model_steps
    noisy, _ = _mountaincar_search(rollout="greedy", epsilon=0.1, tree_depth=2)
    a, b = (noisy.search(state, 0, Budget(iterations=n), seed=2) for n in (200, 2000))
    assert b.model_steps > a.model_steps


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_rollout_holds_its_action_for_rollout_repeat_steps() -> None:
    held, state = _mountaincar_search(rollout="greedy", epsilon=0.0, rollout_repeat=None)
    same, _ = _mountaincar_search(rollout="greedy", epsilon=0.0, rollout_repeat=held.config.repeat)
    single, _ = _mountaincar_search(rollout="greedy", epsilon=0.0, rollout_repeat=1)
    runs = [s.search(state, 0, Budget(iterations=40), seed=2).values for s in (held, same, single)]
    assert held.config.repeat == 4
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


def test_rollout_repeat_out_of_range_is_refused_naming_the_field() -> None:
    from agent.models.base import ParamError

    with pytest.raises(ParamError, match="rollout_repeat"):
        SearchConfig(rollout_repeat=0)


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_reach_leaf_is_at_least_the_stale_policys_return_where_it_reaches_the_goal() -> None:
    """rollout="reach", depth-1 tree: Ḡ(s, a) ≥ r + γ·(the return of the stale policy's greedy rollout from s'_a),
    which reaches the goal from near it; the uniform rollout with the stale value at its end stays below that."""
    spec = get("mountaincar")
    params = spec.make_params({"force": "0.0015"})
    model = spec.make_model(params)
    q = stale_q("mountaincar", "dqn", None, params)
    gamma = spec.search_config.gamma
    state = model.make_state((0.2, 0.03))

    def greedy_return(s) -> float:
        g, disc = 0.0, 1.0
        for _ in range(150):
            s, r, term = model.step(s, int(np.argmax(q(s))), None)
            g, disc = g + disc * r, disc * gamma
            if term:
                return g
        raise AssertionError("the stale policy did not reach the goal from near it")

    def root_values(rollout: str) -> np.ndarray:
        cfg = dataclasses.replace(spec.search_config, rollout=rollout, rollout_repeat=1, repeat=1, tree_depth=1)
        search = spec.search_on(model, cfg)
        Planner(search, q, 0.0)
        return search.search(state, 0, Budget(iterations=3), seed=0).values

    want = []
    for a in range(3):
        nxt, r, _ = model.step(state, a, None)
        want.append(r + gamma * greedy_return(nxt))
    reach, uniform = root_values("reach"), root_values("uniform")
    assert np.all(reach >= np.array(want) - 1e-9)
    assert np.any(uniform < np.array(want) - 1e-6)


def _discounted_episode(planner: Planner, model, state, gamma: float, steps: int = 200) -> tuple[float, int]:
    """The discounted return of ``planner`` played on ``model`` from ``state``, and its guarded decisions."""
    g, disc, guarded = 0.0, 1.0, 0
    for t in range(steps):
        d = planner.decide(state, t, Budget(iterations=30), seed=t)
        guarded += d.guarded
        state, r, term = model.step(state, d.action, None)
        g, disc = g + disc * r, disc * gamma
        if term:
            break
    return g, guarded


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_fortified_decision_does_at_least_what_the_stale_policy_does() -> None:
    """guard="fortified" on an exact deterministic model: with a mix that picks the search's worst action, the
    episode's discounted return is still at least the stale policy's alone (and without the guard it is not)."""
    spec = get("mountaincar")
    params = spec.make_params({"force": "0.0015"})
    model = spec.make_model(params)
    q = stale_q("mountaincar", "dqn", None, params)
    gamma = spec.search_config.gamma

    def worst(q_values, g, alpha):
        return np.where(np.isnan(g), -np.inf, -g)

    def planner(guard: str, alpha: float) -> Planner:
        search = spec.search_on(model, dataclasses.replace(spec.search_config, guard=guard))
        search.warm_up()
        return Planner(search, q, alpha, mix_fn=worst)

    for seed in (0, 1):
        start = model.initial(np.random.default_rng(seed))
        alone, _ = _discounted_episode(Planner(spec.search_on(model), q, 1.0), model, start, gamma)
        fortified, guarded = _discounted_episode(planner("fortified", 0.5), model, start, gamma)
        unguarded, _ = _discounted_episode(planner("none", 0.5), model, start, gamma)
        assert fortified >= alone - 1e-9 and guarded > 0
        assert unguarded < alone


def _plain_mountaincar(force: str = "0.001", **changes):
    """MountainCar's search without a stale Q (the search alone), on the model of ``force``."""
    spec = get("mountaincar")
    model = spec.make_model(spec.make_params({"force": force}))
    search = spec.search_on(model, dataclasses.replace(spec.search_config, **changes))
    search.warm_up()
    return spec, model, search


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_a_search_without_a_stale_q_keeps_its_best_trajectory_exactly() -> None:
    """Searched without a stale Q, the best iteration's actions (its tree path's, then its rollout's, which hold an
    action ``uniform_repeat`` steps) replayed on the model return exactly the root return the search backed up."""
    spec, model, search = _plain_mountaincar()
    assert search.retains and not search.guards
    state = model.initial(np.random.default_rng(3))
    res = search.search(state, 0, Budget(iterations=200), seed=1)
    n = int(search.best[1])
    assert n > 0 and np.isfinite(res.values).all()
    plan = search.best_plan[:n].copy()
    search.plan[:n] = plan
    replay, _ = search.held_return(state, 0, n)
    assert replay == pytest.approx(search.best[0], abs=1e-9)
    assert search.best[0] >= res.values.max() - 1e-9  # the best of the iterations, above every mean
    tree = search.config.repeat * search.config.tree_depth
    rollout = plan[tree:]
    changes = np.flatnonzero(np.diff(rollout)) + 1  # where a held action ends
    assert len(rollout) > 32 and all(k % search.config.uniform_repeat == 0 for k in changes)


@pytest.mark.slow  # compiles the search for another model (seconds)
def test_the_search_alone_keeps_the_best_plan_found_so_the_episode_returns_at_least_it() -> None:
    """On an exact deterministic model, a decision of the search alone (no stale Q) with the guard is the next step
    of the best plan known: from every step on, the discounted return the episode then gets is at least what the
    plan held at that step promised. Without the guard, the search alone does not reach MountainCar's goal."""
    spec, model, search = _plain_mountaincar()
    gamma = search.config.gamma
    planner = Planner(search, None, 0.0)
    state = model.initial(np.random.default_rng(0))
    promised, rewards = [], []
    for t in range(model.max_steps):
        d = planner.decide(state, t, Budget(iterations=100), seed=t)
        held, _ = search.held_return(state, t, search.plan_len)
        promised.append(held if search.plan_len else -np.inf)
        state, r, term = model.step(state, d.action, None)
        rewards.append(r)
        if term:
            break
    assert term, "the search alone with its best plan kept should reach the goal at force 0.001"
    for t, want in enumerate(promised):
        got = sum(gamma**k * r for k, r in enumerate(rewards[t:]))
        assert got >= want - 1e-9
    _, _, bare = _plain_mountaincar(guard="none")
    assert not bare.retains
    alone = Planner(bare, None, 0.0)
    state = model.initial(np.random.default_rng(0))
    for t in range(model.max_steps):
        state, _, term = model.step(state, alone.decide(state, t, Budget(iterations=100), seed=t).action, None)
        assert not term


def test_uniform_repeat_out_of_range_is_refused_naming_the_field() -> None:
    from agent.models.base import ParamError

    with pytest.raises(ParamError, match="uniform_repeat"):
        SearchConfig(uniform_repeat=0)


def test_a_guard_is_refused_where_the_stale_policy_cannot_be_simulated() -> None:
    from agent.models.base import ParamError
    from agent.search.uct import UCTSearch

    with pytest.raises(ParamError, match="guard"):
        SearchConfig(guard="always")
    with pytest.raises(ValueError, match="guard='fortified' needs a compiled model"):
        UCTSearch(get("cartpole").make_model(get("cartpole").make_params({})), SearchConfig(guard="fortified"))


@pytest.mark.slow  # compiles the generic kernels for Acrobot (seconds)
def test_the_specialised_kernels_decide_as_the_generic_ones(monkeypatch, tmp_path) -> None:
    """agent.search.specialized: the generated module numba caches gives the same values, model steps and
    fortified actions, bit for bit, as the generic kernels that take the model's functions as arguments."""
    from agent.search import specialized

    monkeypatch.setenv("PAMCTS_KERNEL_DIR", str(tmp_path))
    specialized._load.cache_clear()
    spec = get("acrobot")
    params = spec.make_params({"link_mass_1": "2", "link_mass_2": "2"})
    model = spec.make_model(params)
    q = stale_q("acrobot", "dqn", None, params)

    def play(search) -> list:
        planner = Planner(search, q, 0.5)
        state, out = model.initial(np.random.default_rng(4)), []
        for t in range(15):
            d = planner.decide(state, t, Budget(iterations=60), seed=t)
            out.append((d.action, d.g.tolist(), d.model_steps, d.guarded))
            state, _, _ = model.step(state, d.action, None)
        return out

    fast = spec.search_on(model)
    assert fast._kernels.specialised and list(tmp_path.glob("pamcts_kernel_*.py"))
    text = next(tmp_path.glob("pamcts_kernel_*.py")).read_text()
    assert "(step, features" not in text and "_step(fp, " in text
    monkeypatch.setattr(specialized, "kernels", lambda dyn: None)
    generic = spec.search_on(model)
    assert not generic._kernels.specialised
    assert play(fast) == play(generic)
    specialized._load.cache_clear()
