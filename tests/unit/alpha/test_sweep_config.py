"""The α sweep's configuration and its strategies as separate units: SweepConfig, Halving, Racing, the scorers."""

from __future__ import annotations

import pytest

from agent import get_env
from agent.alpha import (
    DEFAULT_GRID,
    EpisodeSweep,
    Halving,
    OneRound,
    Racing,
    SweepConfig,
    TablesSweep,
    exact_sweep,
    pruning,
    select_alpha,
)
from agent.envs import make_params, make_search
from agent.envs.spec import Preset
from agent.experiments.evaluate import stale_q
from agent.models import ParamError
from agent.planner import build_search, choose_search


@pytest.mark.parametrize("field,value,accepted", [
    ("grid", (0.0, 1.5), "[0, 1]"), ("grid", (), "[0, 1]"), ("grid", ("x",), "[0, 1]"),
    ("iterations", 0, "[1, inf)"), ("episodes", 0, "≥ 1"), ("horizon", 0, "≥ 1"),
    ("ties", "worst", "best, smallest"), ("score", "luck", "episodes"), ("searches", 1, "[2, inf)"),
    ("tolerance", -1.0, "[0, inf)"), ("racing", -2.0, "(0, inf)"), ("time_budget_s", 0.0, "(0, inf)"),
])
def test_a_bad_option_names_its_field_and_range(field, value, accepted) -> None:
    with pytest.raises(ParamError) as err:
        SweepConfig(**{field: value})
    assert err.value.field == field and accepted in str(err.value)


def test_options_that_cannot_go_together_are_refused() -> None:
    with pytest.raises(ParamError, match="racing"):
        SweepConfig(racing=2.0, halving=False)
    with pytest.raises(ParamError, match="racing"):
        SweepConfig(racing=2.0, score="tables")
    with pytest.raises(ParamError, match="max_episodes"):
        SweepConfig(racing=2.0, episodes=16, max_episodes=8)


def test_the_grid_is_sorted_once_and_the_config_frozen() -> None:
    cfg = SweepConfig(grid=(1, 0.5, 0, 0.5))
    assert cfg.grid == (0.0, 0.5, 1.0) and SweepConfig().grid == DEFAULT_GRID
    with pytest.raises(AttributeError):
        cfg.iterations = 3  # type: ignore[misc]
    assert cfg.replace(iterations=3).iterations == 3 and cfg.iterations == 25
    with pytest.raises(ParamError, match="iterations"):
        cfg.replace(iterations=0)


def test_for_preset_fills_given_then_preset_then_defaults() -> None:
    preset = Preset(sweep_grid=(0.0, 1.0), sweep_iterations=7, sweep_score="auto", sweep_ties="smallest")
    cfg = SweepConfig.for_preset(preset, defaults={"iterations": 3, "episodes": 4, "horizon": 50},
                                 iterations=None, horizon=9, time_budget_s=2.0)
    assert (cfg.grid, cfg.iterations, cfg.episodes, cfg.horizon) == ((0.0, 1.0), 7, 4, 9)
    assert (cfg.score, cfg.ties, cfg.time_budget_s) == ("auto", "smallest", 2.0)
    assert SweepConfig.for_preset(None) == SweepConfig()
    with pytest.raises(ParamError) as err:
        SweepConfig.for_preset(preset, depth=3)
    assert err.value.field == "depth" and "grid" in str(err.value)


def test_resolved_scores_for_the_model() -> None:
    lake = make_search("frozenlake", make_params("frozenlake", {}))
    pole = make_search("cartpole", make_params("cartpole", {}))
    assert SweepConfig(score="auto").resolved(lake.model).score == "tables"
    assert SweepConfig(score="auto").resolved(pole.model).score == "margin"
    assert SweepConfig(score="exact", racing=2.0).resolved(lake.model).score == "episodes"
    with pytest.raises(ParamError, match="tabular"):
        SweepConfig(score="tables").resolved(pole.model)


def test_halving_keeps_the_better_half_and_stops_at_two() -> None:
    returns = {0.0: [0.1, 0.2], 0.5: [0.9, 0.8], 0.75: [0.5, 0.5], 1.0: [0.95, 0.9]}
    assert Halving(8, "best").next_round([0.0, 0.5, 0.75, 1.0], returns, 8) == ([0.5, 1.0], 16)
    assert Halving(8, "smallest").next_round([0.0, 0.5, 0.75, 1.0], returns, 8) == ([0.0, 1.0], 16)
    assert Halving(8, "best").next_round([0.5, 1.0], returns, 16) == ([0.5, 1.0], None)


def test_racing_drops_the_clearly_worse_and_doubles_until_its_cap() -> None:
    returns = {0.0: [0.0] * 8, 0.5: [1.0, 0.9, 1.0, 0.8] * 2, 1.0: [1.0, 0.9] * 4}
    alive, target = Racing(2.0, 64).next_round([0.0, 0.5, 1.0], returns, 8)
    assert alive == [0.5, 1.0] and target == 16
    assert Racing(2.0, 8).next_round([0.5, 1.0], returns, 8)[1] is None


def test_pruning_follows_the_config() -> None:
    assert isinstance(pruning(SweepConfig()), Halving)
    assert isinstance(pruning(SweepConfig(racing=2.0)), Racing)
    assert isinstance(pruning(SweepConfig(halving=False)), OneRound)


def test_a_config_and_its_keywords_sweep_alike() -> None:
    search = make_search("frozenlake", make_params("frozenlake", {"p": "19/30"}))
    q = stale_q("frozenlake")
    cfg = SweepConfig(grid=(0.0, 0.5, 1.0), iterations=10, episodes=3, horizon=40)
    a = select_alpha(search, q, cfg, seed=4)
    b = select_alpha(search, q, grid=[0, 0.5, 1], iterations=10, episodes=3, horizon=40, seed=4, score="episodes",
                     ties="best")
    c = EpisodeSweep(search, q, cfg, seed=4).run()
    assert a.alpha == b.alpha == c.alpha and a.scores == b.scores == c.scores


def test_the_tables_and_exact_scorers_run_alone() -> None:
    spec = get_env("frozenlake")
    params = make_params("frozenlake", {"p": "19/30"})
    q = stale_q("frozenlake", params=params)
    sampled = make_search("frozenlake", params)
    cfg = SweepConfig(grid=(0.0, 0.5, 1.0), iterations=20, score="tables", searches=4)
    alone = TablesSweep(sampled, q, cfg, seed=1).run()
    assert alone.score == "tables" and alone.scores == select_alpha(sampled, q, cfg, seed=1).scores
    exact = build_search(spec, params, choose_search(spec))  # the tabular preset's seed-free search
    cfg = SweepConfig(grid=(0.0, 0.5, 1.0), iterations=20, score="exact", horizon=100)
    res = exact_sweep(exact.fresh(), q, cfg)
    assert res.score == "exact" and res.scores == select_alpha(exact, q, cfg, seed=99).scores
