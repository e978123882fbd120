"""Any FrozenLake map and any Cliff size: the model, the world, the CLI, the estimator, the stale Q, the nodes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from agent.cli import main
from agent.envs import get, make_model, make_params, make_world
from agent.models import ParamError
from agent.models.cliffwalking import CliffParams
from agent.models.tabular import TabularState

LAKE4 = "SFFF/FHFH/FFFH/HFFG"
#: (rows, cols) of the Cliffs tried besides the paper's 4x12; 10x30 has a move limit above 100 (160).
SIZES = [(2, 3), (3, 7), (5, 20), (10, 30)]


def cli(capsys, *args: str) -> tuple[int, str, str]:
    """``pamcts ARGS`` in this process: (exit code, stdout, stderr)."""
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def cliff_sets(rows: int, cols: int, **more: str) -> dict[str, str]:
    return {"rows": str(rows), "cols": str(cols), **more}


# -- params ---------------------------------------------------------------------------------------------


def test_the_paper_cliff_is_unchanged_on_the_wire_and_in_its_geometry() -> None:
    for params in (CliffParams(), CliffParams(p=0.2, rows=4, cols=12), make_params("cliffwalking", {"p": "0.2"}),
                   make_params("cliffwalking", cliff_sets(4, 12, p="0.2"))):
        assert params.to_dict() == {"p": params.p}  # stored results, sidecars and messages stay as they were
        assert (params.start, params.goal, params.cliff) == (36, 47, frozenset(range(37, 47)))
        assert params.max_steps == make_model("cliffwalking", params).max_steps == 100
    assert get("cliffwalking").stationary_params(make_params("cliffwalking", {"p": "0.3"})) == CliffParams()


@pytest.mark.parametrize(("rows", "cols"), SIZES)
def test_cliff_size_round_trips_and_keeps_its_grid(rows: int, cols: int) -> None:
    spec = get("cliffwalking")
    params = spec.make_params(cliff_sets(rows, cols, p="1/3"))
    assert params.to_dict() == {"p": 1 / 3, "rows": rows, "cols": cols}
    assert spec.params_from_dict(params.to_dict()) == params
    assert spec.params_from_dict(json.loads(json.dumps(params.to_dict()))) == params
    assert (params.start, params.goal) == ((rows - 1) * cols, rows * cols - 1)
    assert params.max_steps == max(100, 4 * (rows + cols))
    assert spec.stationary_params(params) == CliffParams(rows=rows, cols=cols)  # the grid stays, the slip goes
    assert spec.merge_sets(cliff_sets(rows, cols), {"p": "0.2"}) == cliff_sets(rows, cols, p="0.2")
    assert spec.noisy(params, {"p": 0.25}) == replace(params, p=0.25)


@pytest.mark.parametrize(("sets", "field", "needle"), [
    ({"rows": "1"}, "rows", "[2, 64]"), ({"rows": "65"}, "rows", "[2, 64]"), ({"cols": "2"}, "cols", "[3, 64]"),
    ({"cols": "5.5"}, "cols", "integer"), ({"rows": "x"}, "rows", "integer"), ({"size": "5"}, "size", "rows"),
])
def test_bad_cliff_sizes_are_refused_naming_the_field_and_the_range(sets: dict, field: str, needle: str) -> None:
    with pytest.raises(ParamError) as e:
        make_params("cliffwalking", sets)
    assert e.value.field == field and needle in str(e.value)
    for bad in ({"p": 0.1, "rows": 5.5}, {"p": 0.1, "cols": True}, {"p": 0.1, "rows": 0}):
        with pytest.raises(ParamError):
            get("cliffwalking").params_from_dict(bad)


# -- model and world --------------------------------------------------------------------------------------


@pytest.mark.parametrize(("rows", "cols"), SIZES)
@pytest.mark.parametrize("p", ["0", "0.3"])
def test_cliff_model_matches_the_world_transition_by_transition(rows: int, cols: int, p: str) -> None:
    params = make_params("cliffwalking", cliff_sets(rows, cols, p=p))
    model = make_model("cliffwalking", params)
    tables = model.tables
    world = make_world("cliffwalking", params)
    env = world.env.unwrapped
    assert tables.n_cells == rows * cols == env.observation_space.n and tables.start == params.start
    for s in range(tables.n_cells):  # every distribution, as tests/unit/models/test_equivalence.py checks the 4x12 one
        if params.ends(s):
            continue
        for a in range(4):
            got = {n: v[0] for n, v in tables.distribution(s, a).items()}
            want = env.outcomes(s, a)
            assert set(got) == set(want) and all(got[n] == pytest.approx(want[n], abs=1e-12) for n in want)
    rng = np.random.default_rng(rows * 100 + cols)
    steps = truncations = 0
    for episode in range(40):
        world.reset(episode)
        assert world.model_state() == model.initial(rng)
        while True:
            s = world.model_state()
            a = int(rng.choice(4, p=[0.2, 0.5, 0.1, 0.2]))  # RIGHT-leaning: some episodes reach the goal
            cell, r, term, trunc = world.step(a)
            dist = tables.distribution(s.cell, a, s.moves)
            assert cell in dist and dist[cell][0] > 0, (s, a, cell)
            assert (dist[cell][1], dist[cell][2]) == (pytest.approx(r, abs=1e-12), term)
            assert world.model_state() == TabularState(cell, s.moves + 1)
            steps += 1
            if term or trunc:
                assert trunc == (world.t == model.max_steps and not term)
                truncations += trunc
                break
    assert steps >= 100
    if p == "0":  # the shortest path: UP, RIGHT along the row above the cliff, DOWN, paid (L + 1 - k) / L
        world.reset(0)
        total = sum(world.step(a)[1] for a in [0] + [1] * (cols - 1) + [2])
        limit = model.max_steps
        assert world.model_state().cell == params.goal and total == pytest.approx((limit - cols) / limit)


def test_cliff_world_takes_a_new_size_at_the_next_reset() -> None:
    world = make_world("cliffwalking", make_params("cliffwalking", {"p": "0"}))
    world.reset(0)
    world.step(0)
    world.set_params(make_params("cliffwalking", cliff_sets(3, 7, p="0")))
    assert world.step(1)[0] == 25  # the episode under way ends on the 4x12 grid
    assert world.reset(1) == 14 and world.env.unwrapped.observation_space.n == 21
    assert world.env.spec.max_episode_steps == 100


def test_paper_rollout_policy_follows_the_grid() -> None:
    from agent.policies.paper_rollouts import paper_rollout_policy

    default = paper_rollout_policy("cliffwalking")
    assert default[36, 0] == default[35, 2] == 1.0 and default.shape == (48, 4)
    params = make_params("cliffwalking", cliff_sets(5, 20))
    policy = paper_rollout_policy("cliffwalking", params)
    assert policy.shape == (100, 4) and np.allclose(policy.sum(axis=1), 1.0)
    assert policy[80, 0] == 1.0 and policy[79, 2] == 1.0 and policy[60, 1] == 1.0
    np.testing.assert_array_equal(paper_rollout_policy("cliffwalking", CliffParams()), default)


# -- the detector's estimator ---------------------------------------------------------------------------------


def test_estimator_on_a_bigger_cliff_recovers_p() -> None:
    spec = get("cliffwalking")
    start = make_params("cliffwalking", cliff_sets(5, 20))
    truth = replace(start, p=0.2)
    world = make_world("cliffwalking", start)
    est = spec.estimator(start)
    rng = np.random.default_rng(5)
    found, changed_at, t, episode = [], -1, 0, 0
    world.reset(0)
    while t < (changed_at + 900 if changed_at >= 0 else 400):
        if changed_at < 0 and t >= 300 and world.t >= 2:
            world.set_params(truth)
            changed_at = t
        s = world.model_state()
        a = int(rng.choice(4, p=[0.35, 0.35, 0.05, 0.25]))  # mostly UP / RIGHT / LEFT: informative moves
        _, _, term, trunc = world.step(a)
        e = est.observe(s, a, world.model_state())
        if e is not None:
            found.append(e)
        t += 1
        if term or trunc:
            episode += 1
            world.reset(episode)
            est.reset_episode()
    assert found and all(e.t >= changed_at for e in found), "no estimate, or a false alarm before the change"
    e = found[0]
    assert abs(e.params.p - 0.2) <= 0.07 and 0.0 < e.sigma["p"] <= est.max_se
    assert (e.params.rows, e.params.cols) == (5, 20) and est.current == e.params


def test_the_shipped_checkpoint_gives_way_to_value_iteration_off_its_map() -> None:
    from agent.policies.dqn import StaleQ
    from agent.policies.optimal import TabularQ
    from agent.policies.stale import stale_q

    assert isinstance(stale_q("cliffwalking"), StaleQ) and isinstance(stale_q("frozenlake"), StaleQ)
    for env, sets in (("cliffwalking", cliff_sets(5, 20, p="0.1")), ("frozenlake", {"map": "4x4", "p": "0.8"})):
        params = make_params(env, sets)
        q = stale_q(env, params=params)
        assert isinstance(q, TabularQ) and q.model.params == get(env).stationary_params(params)
        assert q(TabularState(q.model.tables.n_cells - 1, 0)).shape == (4,)


# -- the CLI: evaluate, select-alpha, train ---------------------------------------------------------------------


def test_frozenlake_4x4_at_p_0_8_with_auto_alpha(capsys) -> None:
    rc, out, _ = cli(capsys, "evaluate", "--env", "frozenlake", "--set", f"map={LAKE4}", "--set", "p=0.8",
                     "--max-steps", "100", "--method", "pamcts", "--alpha", "auto", "--iterations", "100",
                     "--episodes", "20", "--seed", "23", "--json", "--workers", "1")
    assert rc == 0
    r = last_json(out)
    assert r["params"]["map"] == LAKE4.split("/") and r["params"]["slip"][0] == 0.8 and r["episodes"] == 20
    assert 0.0 <= r["mean_return"] <= 1.0 and 0.0 < r["optimal_value"] <= 1.0
    assert 0.0 <= r["alpha"] <= 1.0 and r["alpha"] == r["alpha_selection"]["alpha"]


def test_frozenlake_8x8_evaluates_and_selects_alpha(capsys) -> None:
    rc, out, _ = cli(capsys, "evaluate", "--env", "frozenlake", "--set", "map=8x8", "--set", "p=0.8", "--method",
                     "pamcts", "--alpha", "0.5", "--iterations", "50", "--episodes", "3", "--json", "--workers", "1")
    assert rc == 0 and len(last_json(out)["params"]["map"]) == 8 and "optimal_value" in last_json(out)
    rc, out, _ = cli(capsys, "select-alpha", "--env", "frozenlake", "--set", "map=8x8", "--set", "p=0.8",
                     "--iterations", "10", "--sweep-episodes", "2", "--grid", "0,0.5,1", "--json")
    assert rc == 0 and last_json(out)["alpha"] in (0.0, 0.5, 1.0)


@pytest.mark.parametrize(("rows", "cols"), [(3, 7), (5, 20)])
def test_other_cliff_sizes_evaluate_and_select_alpha(capsys, rows: int, cols: int) -> None:
    sets = ["--set", f"rows={rows}", "--set", f"cols={cols}", "--set", "p=0.1"]
    rc, out, _ = cli(capsys, "evaluate", "--env", "cliffwalking", *sets, "--method", "pamcts", "--alpha", "auto",
                       "--iterations", "50", "--episodes", "4", "--sweep-episodes", "2", "--grid", "0,0.5,1",
                       "--json", "--workers", "1")
    assert rc == 0
    r = last_json(out)
    assert r["params"] == {"p": 0.1, "rows": rows, "cols": cols} and 0 < r["optimal_value"] < 1
    for how in (["--rollout", "paper"], ["--rollout", "stale-q"], ["--backup", "bellman"]):
        rc, out, _ = cli(capsys, "evaluate", "--env", "cliffwalking", *sets, "--method", "mcts", *how,
                         "--iterations", "30", "--episodes", "2", "--json", "--workers", "1")
        assert rc == 0 and last_json(out)["params"]["rows"] == rows, how
    # the default search is seed-free: the tables score it exactly
    for score, scored in (("episodes", "episodes"), ("tables", "exact"), ("exact", "exact")):
        rc, out, _ = cli(capsys, "select-alpha", "--env", "cliffwalking", *sets, "--score", score, "--iterations",
                         "10", "--sweep-episodes", "2", "--grid", "0,0.5,1", "--json")
        assert rc == 0
        res = last_json(out)
        assert res["score"] == scored and res["alpha"] in (0.0, 0.5, 1.0) and res["params"]["cols"] == cols


def test_grid_helpers_sweep_and_evaluate_another_cliff_size() -> None:
    from agent.experiments.evaluate import EvalSpec
    from agent.experiments.grid import Cell, SweepConfig, sweep_spec
    from agent.experiments.reproduce import run_chunk

    spec = EvalSpec(env="cliffwalking", sets=cliff_sets(5, 20, p="0.1"), method="pamcts", alpha=0.5, iterations=30,
                    episodes=2)
    sweep = run_chunk({"cell": Cell("sweep", sweep_spec(spec), sweep=SweepConfig(grid=(0.0, 1.0), iterations=10,
                                                                                 episodes=2, score="tables"))})
    # the default search is seed-free: every one of the 100 cells' policy is evaluated exactly
    got = sweep["sweep"]
    assert got["alpha"] in (0.0, 1.0) and got["score"] == "exact" and got["cells"] == 100
    paper = run_chunk({"cell": Cell("sweep", sweep_spec(replace(spec, preset="paper", backup="mean")),
                                    sweep=SweepConfig(grid=(0.0, 1.0), iterations=10, episodes=2, score="tables"))})
    assert paper["sweep"]["score"] == "tables" and paper["sweep"]["cells"] == 81  # 100 cells less the 19 ends
    rows = run_chunk({"cell": Cell("eval", spec), "lo": 0, "hi": 2})["rows"]
    assert len(rows) == 2 and all(0.0 <= r["return"] < 1.0 for r in rows)


def test_checkpoints_that_do_not_fit_are_refused_naming_both_shapes(capsys, tmp_path: Path) -> None:
    import torch

    from agent.policies.checkpoints import save_checkpoint

    run = ["--method", "pamcts", "--alpha", "0.5", "--iterations", "5", "--episodes", "1", "--workers", "1"]
    rc, _, err = cli(capsys, "evaluate", "--env", "frozenlake", "--set", "map=4x4", "--checkpoint",
                     "agent/checkpoints/dqn_frozenlake", *run)
    assert rc == 2 and "9 inputs" in err and "needs 16" in err and "Traceback" not in err
    rc, _, err = cli(capsys, "evaluate", "--env", "cliffwalking", "--set", "rows=3", "--set", "cols=7",
                     "--checkpoint", "agent/checkpoints/dqn_cliffwalking", *run)
    assert rc == 2 and "48 inputs" in err and "needs 21" in err and "Traceback" not in err
    # the right input size, the wrong number of actions
    layers = [21, 8, 3]
    sd = {"0.weight": torch.zeros(8, 21), "0.bias": torch.zeros(8), "2.weight": torch.zeros(3, 8),
          "2.bias": torch.zeros(3)}
    save_checkpoint(tmp_path / "three", sd, {"kind": "dqn", "env": "cliffwalking", "gamma": 0.99, "layers": layers,
                                             "params": {"p": 0.0, "rows": 3, "cols": 7}, "encoding": "onehot-cell"})
    rc, _, err = cli(capsys, "evaluate", "--env", "cliffwalking", "--set", "rows=3", "--set", "cols=7",
                     "--checkpoint", str(tmp_path / "three"), *run)
    assert rc == 2 and "3 actions" in err and "has 4" in err and "Traceback" not in err


@pytest.mark.parametrize(("env", "sets", "cells", "other"), [
    ("frozenlake", ["map=4x4"], 16, []),
    ("cliffwalking", ["rows=3", "cols=7"], 21, ["rows=3", "cols=8"]),
])
def test_train_makes_a_stale_q_for_that_map(capsys, tmp_path: Path, env: str, sets: list, cells: int,
                                            other: list) -> None:
    from agent.policies.dqn import StaleQ
    from agent.policies.stale import stale_q

    out = tmp_path / f"dqn_{env}"
    rc, stdout, _ = cli(capsys, "train", "dqn", "--env", env, *(a for s in sets for a in ("--set", s)), "--steps",
                        "300", "--eval-episodes", "1", "--no-progress", "--out", str(out))
    assert rc == 0
    meta = last_json(stdout)
    params = make_params(env, dict(s.split("=") for s in sets))
    assert meta["params"] == params.to_dict() and meta["layers"][0] == cells
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["params"] == params.to_dict()
    q = stale_q(env, checkpoint=str(out), params=params)
    assert isinstance(q, StaleQ) and q.table.shape == (cells, 4)
    assert q(TabularState(params.start if env == "cliffwalking" else 0, 0)).shape == (4,)
    run = ["--method", "pamcts", "--alpha", "0.5", "--iterations", "5", "--episodes", "1", "--workers", "1"]
    rc, _, _ = cli(capsys, "evaluate", "--env", env, *(a for s in sets for a in ("--set", s)), "--checkpoint",
                   str(out), *run)
    assert rc == 0
    rc, _, err = cli(capsys, "evaluate", "--env", env, *(a for s in other for a in ("--set", s)), "--checkpoint",
                     str(out), *run)
    assert rc == 2 and f"{cells} inputs" in err  # the default map / another size does not fit it


# -- the three nodes ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("env", "sets", "change", "sweep"), [
    ("frozenlake", {"map": "4x4"}, {"p": "0.8"}, False),
    ("cliffwalking", {"rows": "5", "cols": "20"}, {"p": "0.2"}, True),
])
@pytest.mark.slow
def test_lockstep_nodes_on_another_map(env: str, sets: dict, change: dict, sweep: bool) -> None:
    from node_helpers import SMALL_SWEEP

    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import AlphaSelected, ChangeCommand
    from schemas.wire import decode, encode
    from simulator_node.node import SimulatorNode

    topo = Topology()
    try:
        run = f"size{env}"
        sim = SimulatorNode(env, run, topo.session(listen=True), mode="lockstep", sets=sets)
        det = DetectorNode(env, run, topo.session(), sigma={"p": 0.0}, sets=sets)
        options = {**SMALL_SWEEP, "score": "tables", "searches": 4} if sweep else None
        agent = AgentDaemon(env, run, topo.session(), budget_ms=5, sweep=options, sets=sets,
                            alpha="auto" if sweep else None)
        watcher = topo.session()
        alphas: list = []
        watcher.declare_subscriber(keys.alpha(run), lambda s: alphas.append(decode(AlphaSelected,
                                                                                   s.payload.to_bytes())))
        for node in (sim, det, agent):
            topo.start(node)
        assert wait_for(lambda: sim.applied >= 20), "decisions do not flow"
        stationary = make_params(env, sets)
        last = make_model(env, stationary).tables.n_cells - 1
        assert agent.params == stationary and agent.q(TabularState(last, 0)).shape == (4,)  # the map's stale Q
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env=env, set=change, seq=1)))
        assert wait_for(lambda: agent.version > 0), "the agent never got the new estimate"
        want = make_params(env, {**sets, **change})
        assert agent.params == want and sim.params == want  # the map / size is kept, only p changed
        before = sim.applied
        assert wait_for(lambda: sim.applied >= before + 10), "decisions stopped after the change"
        if sweep:
            assert wait_for(lambda: bool(alphas), 60), "no AlphaSelected"
            assert alphas[0].params_version == agent.version and alphas[0].alpha in SMALL_SWEEP["grid"]
        for node in (sim, agent, det):
            assert "bad-state" not in node.core.rejected and "validation" not in node.core.rejected, \
                node.core.rejected
    finally:
        topo.close()


def test_an_agent_started_without_the_map_takes_it_from_the_first_estimate() -> None:
    """The simulator and the detector run the 4x4 map; the agent was started without ``--set map``. The
    first estimate carries the map: the agent then plans on it, with the stale Q of that map."""
    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import ChangeCommand
    from schemas.wire import encode
    from simulator_node.node import SimulatorNode

    topo = Topology()
    try:
        run, sets = "mapless", {"map": "4x4"}
        sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", sets=sets)
        det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.0}, sets=sets)
        agent = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=None)
        watcher = topo.session()
        for node in (sim, det, agent):
            topo.start(node)
        assert wait_for(lambda: sim.applied + sim.misses >= 5)
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.8"}, seq=1)))
        assert wait_for(lambda: agent.version > 0), "the agent never got the new estimate"
        assert agent.params == make_params("frozenlake", {"map": "4x4", "p": "0.8"})
        assert agent.q(TabularState(15, 0)).shape == (4,)  # a 16-cell stale Q
        before = sim.applied
        assert wait_for(lambda: sim.applied >= before + 20), "decisions do not flow on the 4x4 map"
        assert "validation" not in agent.core.rejected, agent.core.rejected
    finally:
        topo.close()
