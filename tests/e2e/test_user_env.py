"""Environments defined outside the package (tests/user_envs.py), end to end.

The tabular ``chain`` through ``pamcts evaluate`` / ``select-alpha`` in-process, in spawned workers and
in the daemon (lock-step, real Zenoh sessions on 127.0.0.1, the α sweep in a spawned child); the
gymnasium ``CartPole-v1`` through GymCopyModel (replays, params, noise, hooks, evaluate); the examples.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agent.cli import main
from agent.envs import get
from agent.envs.gym_copy import gym_spec
from agent.envs.registry import MODULES_VAR
from agent.models.gym_copy import GymCopyModel
from agent.search.types import Budget, SearchConfig

HERE = Path(__file__).resolve().parents[1]  # tests/: user_envs.py
ROOT = HERE.parent
# user_envs must be importable here and in spawned children (which inherit sys.path), whatever
# pytest's import mode: "prepend" puts tests/ on sys.path for a rootdir without __init__.py, "importlib"
# does not.
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

#: The chain's exact values at p = 0.8 (start in cell 1, goal 4 cells right, pit 1 left): the optimum
#: pushes LEFT (gambler's ruin with 0.8 to the right: (1 - 1/4) / (1 - 1/4**5)); the stale policy pushes
#: RIGHT (0.2 to the right: 3 / 1023). Both within 30 steps, so a touch below.
OPTIMUM_08 = 0.75 / (1 - 0.25**5)
STALE_08 = 3 / 1023


@pytest.fixture(scope="module", autouse=True)
def envs(user_envs):
    """The user's environments, registered for this module only (conftest's ``user_envs``)."""
    return user_envs


def cli(*argv: str) -> dict:
    """``pamcts ARGV --json`` in this process; the last stdout line as a dict."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*argv, "--json"]) == 0
    return json.loads(out.getvalue().strip().splitlines()[-1])


# -- the tabular chain ---------------------------------------------------------------------------------


def test_the_chain_is_tabular_and_its_world_matches_its_tables(envs) -> None:
    spec = get("chain")
    assert spec.tabular and spec.plannable_from_wire
    world = spec.make_world(spec.make_params({"p": "0.3"}))
    counts = {2: 0, 0: 0}
    for seed in range(400):  # cell 1, RIGHT: 0.7 to cell 2, 0.3 into the pit
        world.reset(seed)
        obs, r, term, _ = world.step(envs.RIGHT)
        counts[obs] += 1
        assert term == (obs == 0) and r == 0.0
    assert abs(counts[0] / 400 - 0.3) < 0.07
    dist = spec.make_model(spec.make_params({"p": "0.3"})).tables.distribution(1, envs.RIGHT)
    assert dist == {2: (0.7, 0.0, False), 0: (0.3, 0.0, True)}


def test_evaluate_pamcts_auto_mcts_and_the_dqn_fallback(caplog) -> None:
    common = ("evaluate", "--env", "chain", "--set", "p=0.8", "--iterations", "50", "--episodes", "20",
              "--workers", "1")
    auto = cli(*common, "--method", "pamcts", "--alpha", "auto", "--q", "stale-vi")
    assert abs(auto["optimal_value"] - OPTIMUM_08) < 1e-3
    # the stale Q (learned at p = 0) pushes RIGHT: the sweep must turn it (almost) off at p = 0.8
    assert auto["alpha"] == auto["alpha_selection"]["alpha"] <= 0.3
    assert auto["mean_return"] >= 0.5 and auto["episodes"] == 20 and auto["mean_iterations"] == 50
    mcts = cli(*common, "--method", "mcts")
    assert mcts["alpha"] == 0.0 and mcts["mean_return"] >= 0.5
    assert mcts["optimal_value"] == auto["optimal_value"]
    # the default --q dqn: the chain ships no checkpoint, so the stale Q is value iteration (said in the log)
    with caplog.at_level(logging.INFO, logger="pamcts.stale"):
        dqn = cli(*common, "--method", "pamcts", "--alpha", "1")
    assert "value iteration" in caplog.text and "chain" in caplog.text
    vi = cli(*common, "--method", "pamcts", "--alpha", "1", "--q", "stale-vi")
    assert dqn["returns"] == vi["returns"] and dqn["mean_return"] <= 0.1  # greedy stale: into the pit


def test_select_alpha_on_episodes_and_on_the_tables() -> None:
    tables = cli("select-alpha", "--env", "chain", "--set", "p=0.8", "--score", "tables")
    assert tables["score"] == "exact" and tables["cells"] == 6  # the default search is seed-free: every cell
    sampled = cli("select-alpha", "--env", "chain", "--set", "p=0.8", "--score", "tables", "--backup", "mean")
    assert sampled["score"] == "tables" and sampled["cells"] == 4  # cells 1..4 are reachable and not terminal
    # α = 1 is the stale greedy policy, scored exactly on the tables: the gambler's ruin value
    assert abs(tables["scores"]["1.0"] - STALE_08) < 1e-5 and tables["stderr"]["1.0"] == 0.0
    assert tables["alpha"] <= 0.3 and tables["scores"][str(tables["alpha"])] > 0.5
    exact = cli("select-alpha", "--env", "chain", "--set", "p=0.8", "--grid", "0,0.5,1")  # the preset's score
    assert exact["score"] == "exact" and exact["alpha"] == 0.0 and exact["scores"]["1.0"] == tables["scores"]["1.0"]
    episodes = cli("select-alpha", "--env", "chain", "--set", "p=0.8", "--grid", "0,0.5,1", "--score", "episodes")
    assert episodes["score"] == "episodes" and episodes["alpha"] == 0.0
    assert episodes["scores"]["0.0"] > episodes["scores"]["1.0"] + 0.3
    bellman = cli("select-alpha", "--env", "chain", "--set", "p=0.8", "--score", "tables", "--backup", "bellman",
                  "--grid", "0,1")
    assert bellman["alpha"] == 0.0


@pytest.mark.slow
def test_evaluate_in_spawned_workers_finds_the_env() -> None:
    """Workers are spawned: they import user_envs from PAMCTS_ENV_MODULES; results do not depend on them."""
    argv = ("evaluate", "--env", "chain", "--set", "p=0.8", "--method", "pamcts", "--alpha", "0.2",
            "--iterations", "30", "--episodes", "6", "--seed", "3")
    two = cli(*argv, "--workers", "2")
    one = cli(*argv, "--workers", "1")
    assert two["workers"] == 2 and one["workers"] == 1
    assert two["returns"] == one["returns"] and two["decisions"] == one["decisions"]


@pytest.mark.slow
def test_daemon_lockstep_with_a_change_of_p_and_the_alpha_sweep() -> None:
    """The three nodes in-process on real Zenoh sessions (agent.nodes.harness.Topology); the α sweep
    runs in a spawned child, which must find the chain through PAMCTS_ENV_MODULES."""
    from node_helpers import collect_alphas_and_decisions

    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import ChangeCommand
    from schemas.wire import encode
    from simulator_node.node import SimulatorNode

    run, topo = "userchain", Topology()
    try:
        sim = SimulatorNode("chain", run, topo.session(listen=True), mode="lockstep")
        det = DetectorNode("chain", run, topo.session(), sigma={"p": 0.0})
        # the sweep's seed is the estimate's seq (wall-clock ms): enough searches that α = 0 wins any of them
        sweep = {"grid": (0.0, 0.5, 1.0), "iterations": 25, "episodes": 2, "horizon": 30, "time_budget_s": 30.0,
                 "score": "tables", "searches": 16}
        agent = AgentDaemon("chain", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto")
        watcher = topo.session()
        alphas, decisions = collect_alphas_and_decisions(watcher, run)
        for node in (sim, det, agent):
            topo.start(node)
        assert wait_for(lambda: sim.applied >= 10), "decisions do not flow"
        assert agent.version == 0 and all(d.params_version == 0 for d in decisions)
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="chain", set={"p": "0.8"}, seq=1)))
        assert wait_for(lambda: agent.version > 0), "the agent never got the new estimate"
        assert sim.params.p == 0.8 and agent.params.p == 0.8 and agent.estimate_seq == det.seq  # σ = 0
        assert agent.version == sim.version == 1  # the simulator's version of the params
        assert wait_for(lambda: bool(alphas), 40), "no AlphaSelected: the sweep child did not find the env"
        assert alphas[0].params_version == agent.version
        # on the tables at p = 0.8: α = 0 scores ~0.6, α = 1 exactly the stale greedy policy's 3/1023
        scores = alphas[0].scores
        assert alphas[0].alpha == 0.0 and scores["0.0"] > 0.3 and abs(scores["1.0"] - STALE_08) < 1e-5
        assert wait_for(lambda: agent.alpha == 0.0)
        n = len(decisions)
        assert wait_for(lambda: len(decisions) > n + 5)
        assert decisions[-1].params_version == agent.version and decisions[-1].alpha == 0.0
    finally:
        topo.close()


# -- gymnasium envs through GymCopyModel -----------------------------------------------------------------


def test_gym_copy_replays_the_real_env(envs) -> None:
    spec = get("gymcartpole")
    world, model = spec.make_world(), spec.make_model()
    ref = gym.make("CartPole-v1")  # an untouched env, stepped alongside: the model must not disturb the world
    world.reset(7)
    obs, _ = ref.reset(seed=7)
    rng, acts = np.random.default_rng(0), np.random.default_rng(1)
    for _ in range(60):
        a = int(acts.integers(2))
        state = world.model_state()
        before = state.obs.copy()
        nxt, r, term = model.step(state, a, rng)
        again, _, _ = model.step(state, a, rng)  # the state is not modified by a step
        assert np.array_equal(state.obs, before) and np.array_equal(again.obs, nxt.obs)
        w_obs, w_r, w_term, _ = world.step(a)
        obs, ref_r, ref_term, _, _ = ref.step(a)
        assert np.array_equal(nxt.obs, w_obs) and np.array_equal(w_obs, obs)
        assert (r, term) == (w_r, w_term) == (ref_r, ref_term)
        assert np.array_equal(model.state_vector(nxt), np.asarray(obs, dtype=np.float64))
        if term:
            break
    # a deterministic env: one key per (state, action), so repeated steps land on one node
    assert model.key(model.step(state, 0, rng)[0]) == model.key(model.step(state, 0, rng)[0])
    assert model.key(model.step(state, 0, rng)[0]) != model.key(model.step(state, 1, rng)[0])


def test_gym_copy_plans_with_its_own_params(envs) -> None:
    spec = get("gymcartpole")
    start = spec.make_model().initial(None)  # the README's idiom: the seed-0 start
    assert np.array_equal(start.obs, spec.make_model().initial(None).obs)
    heavy = spec.make_params({"gravity": "25", "masspole": "0.5"})
    model = spec.make_model(heavy)
    world = spec.make_world()  # the default physics
    world.reset(3)
    state = world.model_state()
    ref = gym.make("CartPole-v1").unwrapped
    ref.reset(seed=3)
    envs.set_pole(ref, heavy)
    nxt, _, _ = model.step(state, 1, np.random.default_rng(0))
    want, *_ = ref.step(1)
    assert np.array_equal(nxt.obs, want)
    assert not np.array_equal(nxt.obs, world.step(1)[0])  # the world's physics would go elsewhere
    assert world.env.unwrapped.gravity == 9.8  # and the world's env was not touched


def test_gym_copy_noise_from_the_search_or_from_the_copy() -> None:
    def lake(params):
        return gym.make("FrozenLake-v1", is_slippery=True)

    search_noise = GymCopyModel(lake, None)
    start = search_noise.initial(np.random.default_rng(0))
    rng = np.random.default_rng(0)
    seen = [int(search_noise.step(start, 2, rng)[0].obs) for _ in range(600)]  # RIGHT from 0: 0, 1 or 4
    for cell in (0, 1, 4):
        assert abs(seen.count(cell) / 600 - 1 / 3) < 0.07
    # noise="copy": the copy replays the real env's own draws, step for step
    replay = GymCopyModel(lake, None, noise="copy")
    real = lake(None).unwrapped
    obs, _ = real.reset(seed=11)
    for a in (2, 2, 1, 1, 2, 1, 2, 1):
        state = replay.capture(real, obs)
        nxt, r, term = replay.step(state, a, rng)
        obs, r2, term2, _, _ = real.step(a)
        assert (int(nxt.obs), r, term) == (int(obs), r2, term2)
        if term:
            break


def test_gym_copy_clone_restore_hooks_give_the_same_search(envs) -> None:
    def clone(env):
        return (tuple(env.state), env.steps_beyond_terminated)

    def restore(env, snap):
        env.state, env.steps_beyond_terminated = np.array(snap[0]), snap[1]

    make = gym_spec("cartpole-snap", "CartPole-v1", clone=clone, restore=restore,
                    search_config=SearchConfig(c=50.0))
    plain = get("gymcartpole")
    snap_world, plain_world = make.make_world(), plain.make_world()
    snap_world.reset(5)
    plain_world.reset(5)
    a = make.make_search().search(snap_world.model_state(), 0, Budget(iterations=100), seed=4)
    b = plain.make_search().search(plain_world.model_state(), 0, Budget(iterations=100), seed=4)
    assert np.array_equal(a.visits, b.visits) and np.allclose(a.values, b.values) and a.iterations == 100
    # from the wire: the observation is CartPole's whole state
    state = plain.decode(plain.make_model(), [0.01, -0.02, 0.03, 0.04], 12)
    assert np.array_equal(state.env.state, [0.01, -0.02, 0.03, 0.04]) and state.obs.dtype == np.float32


def test_evaluate_a_gymnasium_env_with_the_reference_search(capsys) -> None:
    res = cli("evaluate", "--env", "gymcartpole", "--method", "mcts", "--iterations", "20", "--episodes", "2",
              "--max-steps", "30", "--workers", "1")
    assert res["mean_return"] == 30.0 and res["decisions"] == 60 and res["mean_iterations"] == 20
    assert "optimal_value" not in res  # not tabular: no exact ceiling
    changed = cli("evaluate", "--env", "gymcartpole", "--set", "gravity=20", "--method", "mcts", "--iterations", "20",
                  "--episodes", "1", "--max-steps", "30", "--workers", "1")
    assert changed["params"] == {"gravity": 20.0, "masspole": 0.1} and changed["mean_return"] == 30.0
    # PA-MCTS needs a stale Q: a non-tabular env without a checkpoint says how to get one
    capsys.readouterr()
    assert main(["evaluate", "--env", "gymcartpole", "--method", "pamcts", "--alpha", "0.5", "--iterations", "5",
                 "--episodes", "1"]) == 2
    assert "pamcts train" in capsys.readouterr().err


def test_a_trained_stale_q_for_a_gymnasium_env(tmp_path) -> None:
    """``pamcts train dqn`` works on a GymCopyModel env (its observation is the network input), and
    PA-MCTS then mixes that checkpoint in."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["train", "dqn", "--env", "gymcartpole", "--steps", "300", "--out", str(tmp_path / "q"),
                     "--eval-episodes", "1", "--no-progress"]) == 0
    meta = json.loads(out.getvalue().strip().splitlines()[-1])
    assert meta["env"] == "gymcartpole" and meta["layers"][0] == 4 and meta["layers"][-1] == 2
    res = cli("evaluate", "--env", "gymcartpole", "--method", "pamcts", "--alpha", "0.5", "--checkpoint",
              str(tmp_path / "q"), "--iterations", "10", "--episodes", "1", "--max-steps", "20", "--workers", "1")
    assert res["alpha"] == 0.5 and res["decisions"] == res["mean_return"] > 0  # +1 a step
    # the copied path's sweep defaults (GYM_COPY_PRESET): 3 α, a sweep of seconds
    sweep = cli("select-alpha", "--env", "gymcartpole", "--set", "gravity=20", "--checkpoint", str(tmp_path / "q"))
    assert sorted(sweep["scores"]) == ["0.0", "0.5", "1.0"] and sweep["iterations"] == 5 and sweep["wall_s"] < 30


def test_the_nsgym_agent_plans_a_user_env_with_its_own_search(envs) -> None:
    """A registered user env with an NS-Gym adapter and the reference search (no compiled kernel): the NS-Gym
    agent builds its search through the planner's build_search, as the daemon does, and follows the params its
    planning env carries."""
    from dataclasses import replace
    from types import SimpleNamespace

    from agent.envs import register, unregister
    from agent.envs.nsgym import NSGymSpec
    from agent.nsgym import get_agent
    from agent.search.reference import ReferenceSearch

    def read(env):
        return {"gravity": env.unwrapped.gravity, "masspole": env.unwrapped.masspole}

    def state(env, obs):
        return get("gymcartpole").decode(get("gymcartpole").make_model(), list(obs), int(env.t))

    adapter = NSGymSpec(ids=("GymCartPoleTest-v0",), read=read, state=state, ahead=lambda p, trend, k: p,
                        scalars=lambda p: {"gravity": p.gravity, "masspole": p.masspole}, max_steps=30)
    register(replace(get("gymcartpole"), name="nsgymcartpole", nsgym=adapter), replace=True, module="user_envs")
    try:
        agent = get_agent("GymCartPoleTest-v0", iterations=10, budget_ms=None, q=None)
        assert isinstance(agent.search, ReferenceSearch)
        world = gym.make("CartPole-v1")
        obs, _ = world.reset(seed=3)
        world.unwrapped.gravity = 20.0
        planning = SimpleNamespace(unwrapped=world.unwrapped, t=0, delta_change_notification=True)
        action = agent.get_action(obs, planning)
        assert action in (0, 1) and agent.search.model.params.gravity == 20.0
        again = get_agent("GymCartPoleTest-v0", iterations=10, budget_ms=None, q=None)
        assert again.get_action(obs, planning) == action  # seeded by the run seed, the episode and the step
    finally:
        unregister("nsgymcartpole")


@pytest.mark.parametrize("level", ["full", "flag", "none"])
def test_the_nsgym_agent_plays_a_user_env_in_its_own_nsgym_wrapper(envs, level) -> None:
    """A user's spec with an ``nsgym`` adapter, in an NS-Gym ``NSWrapper`` of the user's: ``get_agent`` plans on
    the planning env's p (full notification) or on the drift it estimates from its own transitions."""
    ns_gym = pytest.importorskip("ns_gym", reason="ns-gym is an optional extra")
    from agent.nsgym import env_ids, get_agent

    assert "UserChain-v0" in env_ids()
    update = ns_gym.update_functions.IncrementUpdate(ns_gym.schedulers.ContinuousScheduler(), k=0.02)
    env = envs.ns_chain(update, change_notification=level != "none", delta_change_notification=level == "full")
    agent = get_agent("UserChain-v0", iterations=50, budget_ms=None)
    wins = 0
    for episode in range(6):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            planning = env.get_planning_env()
            action = agent.get_action(obs, planning)
            assert action in (0, 1)
            obs, reward, term, trunc, _ = env.step(action)
            done = term or trunc
        wins += reward == 1.0
    if level == "full":
        assert agent.search.model.params.p > 0.0 and agent.estimator is None  # planned on the drifted p it read
    else:
        assert agent.estimator is not None and agent.estimator.t > 0
    assert wins >= 4  # p stays below 0.1 in these episodes: moving right wins nearly always


# -- the examples ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("example,needles", [
    ("own_tabular_env.py", ("α sweep on the tables: α = ", "in 2 workers (optimal 0.584)")),
    ("gym_copy_env.py", ("-- gravity is now 30.0", "return 10 over 10 steps")),
    ("compiled_model.py", ("slopecart (compiled_spec):", "built-in cartpole kernel:", "ratio ")),
])
@pytest.mark.slow
def test_examples_run(example: str, needles: tuple[str, ...]) -> None:
    env = {k: v for k, v in os.environ.items() if k != MODULES_VAR}  # they register their envs themselves
    p = subprocess.run([sys.executable, f"examples/{example}", "--quick"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    for needle in needles:
        assert needle in p.stdout, p.stdout
