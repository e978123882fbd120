"""The online agent core (agent/online.py) that the daemon and the NS-Gym agent share, without any transport."""

from __future__ import annotations

import pytest

from agent import get_env
from agent.alpha import SweepConfig, select_alpha
from agent.errors import ParamError
from agent.online import OnlineAgent, ResweepRule, SearchCache, StaleQCache, run_sweep
from agent.planner import build_search, choose_search
from agent.search.types import Budget
from agent.seeding import decision_seed, sweep_seed

SWEEP = SweepConfig(grid=(0.0, 0.5, 1.0), iterations=10, episodes=2, horizon=30)


def lake(sets: dict | None = None):
    spec = get_env("frozenlake")
    return spec, spec.make_params(sets or {})


def agent(**kw) -> OnlineAgent:
    spec, params = lake({"p": "19/30"})
    return OnlineAgent(spec, choose_search(spec), params=params, sweep=SWEEP, **kw)


def test_a_change_asks_for_a_sweep_seeded_by_the_params_and_its_alpha_is_kept_for_them() -> None:
    a = agent(seed=5)
    spec, changed = lake({"p": "0.5"})
    request = a.set_params(changed, 1)
    assert request is a.pending and request.version == 1 and request.params == changed.to_dict()
    assert request.seed == sweep_seed(5, changed.to_dict()) and request.choice.reuse is False
    result = run_sweep(spec, request, a.q)
    assert a.alpha_selected(request, result) == result.alpha == a.alpha == a.planner.alpha
    assert a.set_params(lake({"p": "19/30"})[1]) is not None  # other params: a sweep
    assert a.set_params(changed) is None and a.alpha == result.alpha  # these again: the α chosen for them


def test_a_superseded_or_failed_sweep_changes_nothing() -> None:
    a = agent()
    spec = a.spec
    first = a.set_params(spec.make_params({"p": "0.5"}))
    second = a.set_params(spec.make_params({"p": "0.7"}))
    before = a.alpha
    assert a.alpha_selected(first, {"alpha": 0.5}) is None and a.alpha == before
    assert a.alpha_selected(second, None) is None and a.pending is None and a.alpha == before


def test_a_fixed_alpha_never_sweeps() -> None:
    a = agent(fixed_alpha=0.0)
    assert a.sweep is None and a.set_params(a.spec.make_params({"p": "0.5"})) is None and a.alpha == 0.0


def test_the_same_problem_rebinds_its_search_and_another_map_gets_its_own() -> None:
    a = agent()
    search = a.planner.search
    a.set_params(a.spec.make_params({"p": "0.5"}))
    assert a.planner.search is search and a.model.params.slip[0] == pytest.approx(0.5)
    q = a.q
    a.set_params(a.spec.make_params({"map": "4x4"}))
    assert a.planner.search is not search and a.q is not q  # another problem: its search and its stale Q
    a.set_params(a.spec.make_params({"p": "0.9"}))
    assert a.planner.search is search and a.q is q  # back: both kept


def test_a_rebound_search_decides_as_a_fresh_one() -> None:
    a = agent(fixed_alpha=0.0)
    spec, params = lake({"p": "0.5"})
    a.set_params(params)
    budget = Budget(iterations=50)
    fresh = build_search(spec, params, choose_search(spec))
    fresh.warm_up()
    state = a.model.initial(None)
    got = a.decide(state, 2, 0, budget)
    want = fresh.search(state, 0, budget, decision_seed(0, 2, 0))
    assert got.action == int(want.values.argmax()) and list(got.g) == list(want.values)


def test_the_resweep_rule_holds_drifting_params_back() -> None:
    a = agent(resweep=ResweepRule(move=0.2))
    assert a.set_params(a.spec.make_params({"p": "0.5"})) is not None
    assert a.set_params(a.spec.make_params({"p": "0.6"})) is None  # moved 0.1 from the last sweep's
    assert a.set_params(a.spec.make_params({"p": "0.75"})) is not None
    timed = agent(resweep=ResweepRule(move=0.1, seconds=60.0))
    timed.set_params(timed.spec.make_params({"p": "0.5"}))
    assert timed.set_params(timed.spec.make_params({"p": "0.9"})) is None and timed.waiting


def test_a_new_step_limit_plans_for_it_and_sweeps_again() -> None:
    a = agent()
    request = a.set_params(a.spec.make_params({"p": "0.5"}))
    a.alpha_selected(request, {"alpha": 0.5})
    again = a.set_limit(7)
    assert a.model.max_steps == 7 and again is not None and again.max_steps == 7 and a.chosen == {}
    assert a.set_limit(7) is None and a.alpha == 0.5


def test_the_nsgym_settings_forget_alpha_and_leave_q_out_at_zero() -> None:
    a = agent(alpha=0.0, remember=False, q_at_alpha_zero=False)
    assert a.planner.q_fn is None and a.chosen == {}
    request = a.set_params(a.spec.make_params({"p": "0.5"}))
    a.alpha_selected(request, {"alpha": 0.5})
    assert a.planner.q_fn is a.q and a.chosen == {}
    a.new_episode(0.0)
    assert a.alpha == 0.0 and a.planner.q_fn is None and a.due_sweep() is not None  # the rule starts afresh


def test_run_sweep_is_select_alpha_on_the_requests_model() -> None:
    a = agent(seed=3)
    spec, changed = lake({"p": "0.5"})
    request = a.set_params(changed)
    search = build_search(spec, changed, a.sweep_choice)
    direct = select_alpha(search, a.q, SWEEP, seed=request.seed)
    cache = SearchCache(spec)
    assert run_sweep(spec, request, a.q, cache).scores == direct.scores
    assert run_sweep(spec, request, a.q, cache).scores == direct.scores  # the cached search, re-bound


def test_stale_qs_are_loaded_once_per_problem_and_none_without_a_source() -> None:
    spec, params = lake()
    qs = StaleQCache(spec, "stale-vi")
    assert qs(params) is qs(spec.make_params({"p": "0.5"}))  # the same map: one Q
    assert StaleQCache(spec, None)(params) is None


def test_bad_rules_name_their_field() -> None:
    with pytest.raises(ParamError) as err:
        ResweepRule(seconds=-1.0)
    assert err.value.field == "resweep_s"
