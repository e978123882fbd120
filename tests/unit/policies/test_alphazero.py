"""AlphaZero baseline: PUCT search, decision rule, self-play training, checkpoints, shipped networks."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pytest
import torch

from agent.envs import default_params, get, make_model, make_params
from agent.experiments.evaluate import EvalSpec, run_episode
from agent.experiments.train_alphazero import add_train_parser, evaluate_alphazero, run_train, train_alphazero
from agent.models import ParamError
from agent.models.cartpole import CartPoleState
from agent.models.tabular import TabularState
from agent.policies import alphazero as az
from agent.policies.checkpoints import CheckpointError
from agent.search.types import Budget, SearchResult

torch.set_num_threads(1)


def _net(env: str, model, seed: int = 0) -> az.PolicyValueNet:
    torch.manual_seed(seed)
    return az.PolicyValueNet(az.default_spec(env, model))


@pytest.fixture(scope="module")
def lake():
    return make_model("frozenlake", default_params("frozenlake"))  # p = 1: deterministic


def test_network_shape_and_numpy_inference_match_torch() -> None:
    for env in ("cartpole", "frozenlake", "cliffwalking"):
        model = make_model(env, default_params(env))
        net = _net(env, model)
        assert net.layers[0] == net.spec.obs_dim and len(net.layers) == 7  # 5 hidden layers
        assert net.layers[-1] == model.n_actions + 1
        ev = az.NumpyEvaluator(net)
        rng = np.random.default_rng(1)
        states = (
            [CartPoleState(*rng.uniform(-0.1, 0.1, 4)) for _ in range(3)]
            if env == "cartpole"
            else [TabularState(c, 0) for c in (0, 3, 5)]
        )
        for s in states:
            prior, value = ev.evaluate(s)
            with torch.no_grad():
                logits, v = net(torch.from_numpy(az.encode(net.spec, s))[None])
            np.testing.assert_allclose(prior, torch.softmax(logits, -1)[0].numpy(), rtol=1e-4, atol=1e-6)
            assert value == pytest.approx(float(v[0]) * net.spec.value_scale, rel=1e-4, abs=1e-5)
    assert az.default_spec("cartpole", make_model("cartpole", default_params("cartpole"))).value_scale == pytest.approx(
        100.0
    )


def test_puct_respects_its_iteration_budget_and_is_seeded(lake) -> None:
    search = az.AlphaZeroSearch(lake, _net("frozenlake", lake))
    a = search.search(lake.initial(None), 0, Budget(iterations=60), seed=3)
    b = search.search(lake.initial(None), 0, Budget(iterations=60), seed=3)
    assert isinstance(a, SearchResult)
    assert a.iterations == 60 and a.visits.sum() == 60
    np.testing.assert_array_equal(a.visits, b.visits)
    np.testing.assert_array_equal(a.values, b.values)
    assert np.isnan(a.values[a.visits == 0]).all() and np.isfinite(a.values[a.visits > 0]).all()
    assert set(a.extra) >= {"action", "policy", "prior", "root_value", "net_value"}
    assert a.extra["policy"].sum() == pytest.approx(1.0)


def test_puct_time_budget_returns_by_its_deadline() -> None:
    model = make_model("cartpole", default_params("cartpole"))
    search = az.AlphaZeroSearch(model, _net("cartpole", model))
    search.warm_up()
    state = model.initial(np.random.default_rng(0))
    t0 = time.perf_counter()
    res = search.search(state, 0, Budget(ms=20.0), seed=0)
    took = (time.perf_counter() - t0) * 1e3
    # Without a deadline this search would never stop (no iteration cap): returning at all, with
    # iterations done, is what is tested; how close to 20 ms is a benchmark's job (a loaded 2-core
    # machine has stalled this call for 170 ms).
    assert res.iterations > 0 and took < 2000.0


@pytest.mark.parametrize(("cell", "best"), [(5, 1), (7, 2)])  # one step above / left of the goal
def test_puct_finds_the_winning_move_with_an_untrained_net(lake, cell: int, best: int) -> None:
    search = az.AlphaZeroSearch(lake, _net("frozenlake", lake))
    res = search.search(TabularState(cell, 2), 2, Budget(iterations=50), seed=0)
    assert az.decide_action(res) == best == res.extra["action"]
    assert res.values[best] == pytest.approx(1.0)


@pytest.mark.parametrize(("theta_dot", "best"), [(0.6, 1), (-0.6, 0)])
def test_puct_on_cartpole_overrides_a_wrong_prior(theta_dot: float, best: int) -> None:
    """Value ≡ 100 (a perfect balancer) and priors 62 / 38 for the wrong push: terminal children decide."""
    model = make_model("cartpole", default_params("cartpole"))
    net = _net("cartpole", model)
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.copy_(torch.tensor([0.5, 0.0, 1.0] if best == 1 else [0.0, 0.5, 1.0]))
    search = az.AlphaZeroSearch(model, net)
    res = search.search(
        CartPoleState(0.0, 0.0, float(np.sign(theta_dot)) * 0.12, theta_dot), 0, Budget(iterations=100), seed=0
    )
    assert res.extra["prior"][best] < 0.5
    assert az.decide_action(res) == best  # push under the falling pole


def test_closed_loop_children_on_a_stochastic_model() -> None:
    model = make_model("frozenlake", make_params("frozenlake", {"p": "1/3"}))
    search = az.AlphaZeroSearch(model, _net("frozenlake", model))
    assert not search.deterministic and az.AlphaZeroSearch(model, _net("frozenlake", model)).model is model
    res = search.search(model.initial(None), 0, Budget(iterations=200), seed=1)
    assert res.iterations == 200 and res.visits.sum() == 200 and res.model_steps > 200


def test_decision_rule_is_most_visited() -> None:
    res = SearchResult(np.array([5, 9, 9, 1]), np.array([0.9, 0.2, 0.3, 1.0]), 24, 0.0)
    assert az.decide_action(res) == 2  # most visited, the tie broken by the higher mean return
    empty = SearchResult(
        np.zeros(4, np.int64), np.full(4, np.nan), 0, 0.0, extra={"prior": np.array([0.1, 0.2, 0.6, 0.1])}
    )
    assert az.decide_action(empty) == 2  # no search: the highest prior


def test_planner_decides_by_visits_not_by_mean_return(lake) -> None:
    search = az.AlphaZeroSearch(lake, _net("frozenlake", lake))
    planner = az.AlphaZeroPlanner(search)
    d = planner.decide(TabularState(5, 2), 2, Budget(iterations=30), seed=0)
    assert d.action == int(np.argmax(d.visits)) and d.iterations == 30 and not d.fallback
    d0 = planner.decide(TabularState(5, 2), 2, Budget(iterations=0), seed=0)
    assert d0.fallback and d0.iterations == 0 and 0 <= d0.action < 4


@pytest.mark.slow
def test_tiny_training_run_improves_over_its_initial_network(lake) -> None:
    tcfg = az.default_train_config("frozenlake", iterations=8)  # a few seconds
    torch.manual_seed(0)
    net0 = az.PolicyValueNet(az.default_spec("frozenlake", lake))
    start = lake.initial(None)
    before = evaluate_alphazero("frozenlake", net0, iterations=2, episodes=3)["mean"]
    v_before = az.NumpyEvaluator(net0).evaluate(start)[1]
    net, log = az.train("frozenlake", lake, tcfg, seed=0)
    after = evaluate_alphazero("frozenlake", net, iterations=2, episodes=3)["mean"]
    v_after = az.NumpyEvaluator(net).evaluate(start)[1]
    assert log["episodes"] == 8 * tcfg.episodes_per_iter and log["grad_steps"] == 8 * tcfg.grad_steps_per_iter
    assert before == 0.0 and after == 1.0  # 2 PUCT iterations per decision: the network has to know the way
    assert abs(v_before) < 0.1 and v_after > 0.3  # true value γ^3 ≈ 0.97


def test_episode_targets_monte_carlo_and_n_step() -> None:
    ep = az.Episode(rewards=[0.0, 0.0, 1.0], search_values=[0.5, 0.6, 0.7])
    np.testing.assert_allclose(az.episode_targets(ep, 0.9, 1.0), [0.81, 0.9, 1.0], rtol=1e-6)
    np.testing.assert_allclose(az.episode_targets(ep, 0.9, 1.0, td_steps=1), [0.54, 0.63, 1.0], rtol=1e-6)
    cut = az.Episode(rewards=[1.0, 1.0], bootstrap=50.0)
    np.testing.assert_allclose(
        az.episode_targets(cut, 0.9, 100.0), [(1 + 0.9 + 0.81 * 50) / 100, (1 + 45) / 100], rtol=1e-6
    )


def test_checkpoint_round_trip_and_errors(tmp_path, lake) -> None:
    net = _net("frozenlake", lake, seed=5)
    meta = {"steps": 7, "env_steps": 11, "seed": 5, "train_wall_s": 0.5, "eval": {"mean": 1.0}}
    pt, side = az.save_checkpoint(tmp_path / "az_test", net, default_params("frozenlake"), meta)
    assert pt.suffix == ".pt" and side.suffix == ".json"
    net2, meta2 = az.load_checkpoint(tmp_path / "az_test", env="frozenlake")
    for k, v in net.state_dict().items():
        torch.testing.assert_close(net2.state_dict()[k], v)
    assert net2.spec == net.spec
    for key in (
        "env",
        "params",
        "gamma",
        "layers",
        "encoding",
        "steps",
        "seed",
        "train_wall_s",
        "eval",
        "value_scale",
        "sha256",
    ):
        assert key in meta2
    assert meta2["kind"] == "alphazero" and meta2["gamma"] == pytest.approx(0.99)
    assert torch.load(pt, weights_only=True).keys() == net.state_dict().keys()
    with pytest.raises(CheckpointError):
        az.load_checkpoint(tmp_path / "az_test", env="cartpole")
    with pytest.raises(CheckpointError):
        az.load_checkpoint(tmp_path / "missing")
    pt.write_bytes(pt.read_bytes()[:100])
    with pytest.raises(CheckpointError):
        az.load_checkpoint(tmp_path / "az_test")


@pytest.mark.parametrize("env", ["cartpole", "frozenlake", "cliffwalking"])
def test_shipped_checkpoints_load_with_complete_sidecars(env: str) -> None:
    net, meta = az.load_checkpoint(env=env)
    assert meta["env"] == env and meta["kind"] == "alphazero"
    assert az.default_checkpoint(env).stat().st_size < 200_000
    assert meta["params"] == default_params(env).to_dict()
    ev = meta["eval"]
    assert ev["iterations_per_decision"] <= 100 and ev["episodes"] >= 10
    target = {"cartpole": 2500.0, "frozenlake": 1.0, "cliffwalking": 0.88}[env]
    assert ev["mean"] == pytest.approx(target, abs=1e-9)


def test_shipped_frozenlake_end_to_end() -> None:
    planner = az.load_planner("frozenlake")
    spec = EvalSpec(env="frozenlake", iterations=50, episodes=5, seed=0)
    assert [run_episode(spec, planner, i)["return"] for i in range(5)] == [1.0] * 5


def test_shipped_cliff_and_cartpole_short_runs() -> None:
    cliff = az.load_planner("cliffwalking")
    spec = EvalSpec(env="cliffwalking", iterations=100, episodes=2, seed=0)
    assert [run_episode(spec, cliff, i)["return"] for i in range(2)] == pytest.approx([0.88, 0.88])
    cart = az.load_planner("cartpole")
    spec = EvalSpec(env="cartpole", iterations=25, episodes=1, seed=0, max_steps=150)
    res = run_episode(spec, cart, 0)
    assert res["return"] == 150.0 and res["iterations"] == 150 * 25


def test_cli_trains_evaluates_and_saves(tmp_path, capsys) -> None:
    ap = argparse.ArgumentParser(prog="pamcts")
    train = ap.add_subparsers(dest="cmd").add_parser("train")
    add_train_parser(train)  # the train parser itself (its kinds are created)
    out = tmp_path / "az_lake"
    args = ap.parse_args(
        [
            "train",
            "alphazero",
            "--env",
            "frozenlake",
            "--iterations",
            "2",
            "--out",
            str(out),
            "--eval-episodes",
            "2",
            "--eval-iterations",
            "20",
            "--no-progress",
        ]
    )
    assert run_train(args) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["env"] == "frozenlake" and last["eval"]["episodes"] == 2
    assert out.with_suffix(".pt").is_file() and out.with_suffix(".json").is_file()
    bad = ap.parse_args(["train", "alphazero", "--env", "frozenlake", "--iterations", "-1", "--no-progress"])
    assert run_train(bad) == 2
    with pytest.raises(ParamError):
        train_alphazero("nosuchenv", 1, 0, tmp_path / "x", progress=False)


def test_lunarlander_net_and_search_run_a_few_iterations() -> None:
    """LunarLander: the 8-dim scaled encoding, numpy == torch, PUCT on a real state; the shipped attempt
    (if present) loads and plays a few decisions through ``pamcts evaluate``'s path."""
    model = make_model("lunarlander", default_params("lunarlander"))
    net = _net("lunarlander", model)
    spec, settings = net.spec, get("lunarlander").alphazero
    assert spec.encoding == settings.encoding and spec.obs_dim == 8 and spec.value_scale == settings.value_scale
    state = model.initial(np.random.default_rng(3))
    x = az.encode(spec, state)
    np.testing.assert_allclose(x, model.state_vector(state) / np.asarray(settings.obs_scale), rtol=1e-6)
    ev = az.NumpyEvaluator(net)
    prior, value = ev.evaluate(state)
    with torch.no_grad():
        logits, v = net(torch.from_numpy(x)[None])
    np.testing.assert_allclose(prior, torch.softmax(logits, -1)[0].numpy(), atol=1e-5)
    assert value == pytest.approx(float(v[0]) * spec.value_scale, abs=1e-4)
    res = az.AlphaZeroSearch(model, ev).search(state, 0, Budget(iterations=12), seed=1)
    assert res.iterations == 12 and res.visits.sum() == 12 and res.model_steps >= 12
    assert 0 <= res.extra["action"] < 4
    EvalSpec(env="lunarlander", method="alphazero", iterations=5, episodes=1).validate()  # no refusal
    if not az.default_checkpoint("lunarlander").is_file():
        pytest.skip("no shipped agent/checkpoints/az_lunarlander")
    _, meta = az.load_checkpoint(env="lunarlander")
    assert meta["encoding"] == settings.encoding and "eval" in meta
    planner = az.load_planner("lunarlander")
    out = run_episode(
        EvalSpec(env="lunarlander", method="alphazero", iterations=5, episodes=1, max_steps=10), planner, 0
    )
    assert len(out["decision_ms"]) <= 10
