"""Best by default: the presets of the registry, the margin score, α at start, returns per version."""

from __future__ import annotations

import subprocess
import sys
import threading
from types import SimpleNamespace

import pytest

import agent
from agent.alpha import check_score, select_alpha
from agent.envs import PAPER, get
from agent.envs.spec import PATIENT_GAMMA
from agent.models import ParamError
from agent.nodes.episodes import EpisodeTally
from agent.planner import choose_search
from agent.policies.stale import stale_q


def test_presets_come_from_the_spec() -> None:
    for env in ("frozenlake", "cliffwalking"):
        best = get(env).preset()
        assert (best.backup, best.reuse, best.gamma) == ("bellman", True, PATIENT_GAMMA)
    assert get("cartpole").preset().sweep_score == "auto" and get("cartpole").preset().backup == "mean"
    assert get("lunarlander").preset().sweep_grid == (0.0, 0.5, 0.9, 1.0)
    for env in agent.env_names():
        assert get(env).preset("paper") == PAPER
    with pytest.raises(ParamError, match="preset"):
        get("cartpole").preset("fastest")


def test_given_options_win_over_the_preset() -> None:
    fl = get("frozenlake")
    assert choose_search(fl) == choose_search(fl, backup="bellman")
    assert choose_search(fl, reuse=False).reuse is False
    assert choose_search(fl, gamma=0.9).gamma == 0.9
    mean = choose_search(fl, mean_only=True)  # a rollout policy or --share asks for the mean backup
    assert (mean.backup, mean.reuse, mean.gamma) == ("mean", False, None)
    assert choose_search(fl, "paper") == choose_search(get("cartpole"), "paper")
    assert choose_search(get("cartpole")).iteration_cap == 300
    assert choose_search(get("cartpole"), "paper").iteration_cap is None


def test_a_time_budget_stops_at_the_presets_iteration_cap() -> None:
    """CartPole's best preset caps a decision under a time budget at 300 iterations; a budget given in
    iterations is kept, and the paper's preset searches until the clock stops it."""
    from agent.search.types import Budget

    best = agent.make_planner("cartpole", sets={"gravity": "50"}, alpha=0.9)
    import numpy as np

    state = best.model.initial(np.random.default_rng(0))
    assert best.decide(state, 0, Budget(ms=50.0), seed=1).iterations == 300
    assert best.decide(state, 0, Budget(iterations=500), seed=1).iterations == 500
    paper = agent.make_planner("cartpole", sets={"gravity": "50"}, alpha=0.9, preset="paper")
    assert paper.decide(state, 0, Budget(ms=50.0), seed=1).iterations > 300
    with pytest.raises(ParamError, match="iteration_cap"):
        agent.Planner(best.search, best.q_fn, 0.5, iteration_cap=0)


def test_make_planner_builds_the_preset_search() -> None:
    from agent.search.dp import BellmanSearch
    from agent.search.uct import UCTSearch

    best = agent.make_planner("frozenlake", sets={"p": "0.8"}, q="stale-vi")
    assert isinstance(best.search, BellmanSearch) and best.search.reuse and best.search.config.gamma == PATIENT_GAMMA
    paper = agent.make_planner("frozenlake", sets={"p": "0.8"}, q="stale-vi", preset="paper")
    assert isinstance(paper.search, UCTSearch)
    # the sweep searches afresh even when the planner's search keeps its graph
    res = select_alpha(best.search, best.q_fn, grid=(0.0, 1.0), iterations=10, episodes=2, horizon=20)
    assert res.alpha in (0.0, 1.0)


def test_auto_score_resolution() -> None:
    assert check_score("auto", True) == "tables"
    assert check_score("auto", True, racing=2.0) == "episodes"
    assert check_score("auto", False, has_margin=True) == "margin"
    assert check_score("auto", False, has_margin=False) == "episodes"
    with pytest.raises(ParamError, match="score"):
        check_score("margin", True, has_margin=False)


def _cartpole_sweep(gravity: float) -> dict:
    params = agent.make_params("cartpole", {"gravity": str(gravity)})
    search = agent.make_search("cartpole", params)
    search.warm_up()
    return select_alpha(search, stale_q("cartpole", params=params), grid=(0.0, 0.5, 0.9, 1.0), iterations=25,
                        episodes=4, horizon=100, seed=1, score="margin")


def test_margin_score_tells_alpha_apart_where_returns_saturate() -> None:
    """Every α survives the 100-step horizon at gravity 9.8 and 50 (returns all 100); the margin does not
    saturate: the stale policy alone on its own problem, and α < 1 after the change."""
    stationary, changed = _cartpole_sweep(9.8), _cartpole_sweep(50.0)
    for res in (stationary, changed):
        assert res.score == "margin" and len({round(s, 6) for s in res.scores.values()}) > 1
        assert all(0 < s < 100 for s in res.scores.values())
    assert stationary.alpha == 1.0
    assert changed.alpha < 1.0


def test_episode_tally_files_returns_under_the_version_at_the_end() -> None:
    t = EpisodeTally()

    def st(ep: int, step: int, r: float, v: int, done: bool = False):
        return SimpleNamespace(episode=ep, step=step, reward=r, params_version=v, terminated=done, truncated=False)

    assert t.observe(st(0, 0, 0.0, 0)) is None
    t.decided(1.0, 0)
    assert t.observe(st(0, 1, 1.0, 0)) is None
    assert t.observe(st(0, 1, 1.0, 0)) is None  # a duplicate counts once
    assert t.observe(st(0, 2, 1.0, 3, done=True)) == (3, 2.0)  # spans a change: the new version
    t.observe(st(1, 0, 0.0, 3))
    t.decided(0.5, 100)
    t.observe(st(1, 1, 0.0, 3, done=True))
    s = t.summary()
    assert s["3"]["episodes"] == 2 and s["3"]["mean_return"] == 1.0 and s["3"]["stderr"] == 1.0
    assert s["3"]["alpha"] == 0.5 and s["3"]["mean_iterations"] == 100
    assert s["0"]["episodes"] == 0 and s["0"]["alpha"] == 1.0
    assert "v3: 2 episodes" in t.line(3)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_evaluate_with_no_flags_runs_pamcts_with_a_sweep() -> None:
    base = ("evaluate", "--env", "frozenlake", "--set", "p=0.8", "--iterations", "20", "--episodes", "2",
            "--workers", "1", "--horizon", "20", "--grid", "0,1", "--json")
    best, paper = _cli(*base), _cli(*base, "--paper")
    assert best.returncode == 0 and paper.returncode == 0, best.stderr + paper.stderr
    assert "α-selection" in best.stderr and "exact score" in best.stderr
    assert '"method": "pamcts"' in best.stdout
    # no sweep option: the tabular preset's own α = 0, no sweep; --alpha auto sweeps anyway
    plain = _cli("evaluate", "--env", "frozenlake", "--set", "p=0.8", "--iterations", "20", "--episodes", "2",
                 "--workers", "1", "--json")
    assert plain.returncode == 0 and "α-selection" not in plain.stderr and '"alpha": 0.0' in plain.stdout
    auto = _cli("evaluate", "--env", "frozenlake", "--set", "p=0.8", "--iterations", "20", "--episodes", "2",
                "--workers", "1", "--alpha", "auto", "--json")
    assert auto.returncode == 0 and "α-selection" in auto.stderr
    bad = _cli("evaluate", "--env", "frozenlake", "--iterations", "5", "--preset", "fast")
    assert bad.returncode == 2 and "preset" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_agent_sweeps_at_start_off_the_stationary_params_and_reports_returns() -> None:
    from node_helpers import SMALL_SWEEP

    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology, wait_for
    from agent.nodes.harness import node_status as status
    from schemas import keys
    from schemas.messages import AlphaSelected
    from schemas.wire import decode
    from simulator_node.node import SimulatorNode

    topo = Topology()
    try:
        run = "start1"
        sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", sets={"p": "19/30"})
        watcher = topo.session()
        alphas: list[AlphaSelected] = []
        lock = threading.Lock()

        def on_alpha(sample) -> None:
            with lock:
                alphas.append(decode(AlphaSelected, sample.payload.to_bytes()))

        watcher.declare_subscriber(keys.alpha(run), on_alpha)
        agent_node = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=SMALL_SWEEP,
                                 sets={"p": "19/30"}, alpha="auto")
        assert agent_node.alpha == 1.0  # until the start-up sweep ends
        for n in (sim, agent_node):
            topo.start(n)
        assert wait_for(lambda: bool(alphas), 60), "no start-up sweep"
        assert alphas[0].params_version == 0 and agent_node.version == 0
        assert wait_for(lambda: sum(t["episodes"] for t in agent_node.tally.summary().values()) >= 2, 60)
        st = status(watcher, run, "agent")
        assert st.returns_by_version["0"].episodes >= 1
        stationary = AgentDaemon("frozenlake", run + "b", topo.session(), budget_ms=5, sweep=SMALL_SWEEP,
                                  alpha="auto")
        topo.nodes.append(stationary)
        assert stationary.alpha == 1.0 and stationary.worker.job is None  # the stored choice: no sweep
    finally:
        topo.close()


def test_a_bad_iteration_cap_exits_2_naming_it() -> None:
    out = subprocess.run([sys.executable, "-m", "agent.cli", "agent", "--env", "cartpole", "--run", "capx",
                          "--iteration-cap", "-1"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "iteration_cap" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_the_daemon_decides_with_the_presets_iteration_cap() -> None:
    from agent.nodes.daemon import AgentDaemon
    from agent.nodes.harness import Topology

    topo = Topology()
    try:
        topo.session(listen=True)
        for run, kw, cap in (("cap1", {}, 300), ("cap2", {"iteration_cap": 0}, None),
                             ("cap3", {"preset": "paper"}, None)):
            node = AgentDaemon("cartpole", run, topo.session(), sweep=None, **kw)
            topo.nodes.append(node)
            assert node.planner.iteration_cap == cap, run
    finally:
        topo.close()


def test_the_daemon_keeps_the_presets_alpha_without_a_sweep() -> None:
    """Tabular envs: the preset's α = 0 on every change, published with no scores, and no sweep worker;
    ``alpha="auto"`` sweeps; a bad α is refused naming it."""
    from node_helpers import SMALL_SWEEP

    from agent.nodes.daemon import AgentDaemon, fixed_alpha
    from agent.nodes.harness import Topology, wait_for
    from change_detector.node import DetectorNode
    from schemas import keys
    from schemas.messages import AlphaSelected, ChangeCommand
    from schemas.wire import decode, encode
    from simulator_node.node import SimulatorNode

    best = get("frozenlake").preset()
    assert fixed_alpha(best, None) == 0.0 and fixed_alpha(best, "auto") is None and fixed_alpha(best, 0.5) is None
    assert fixed_alpha(get("cartpole").preset(), None) is None
    for bad in ("often", 1.5):
        with pytest.raises(ParamError, match="alpha"):
            fixed_alpha(best, bad)
    topo = Topology()
    try:
        run = "fixed1"
        sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep")
        node = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=SMALL_SWEEP)
        assert node.alpha == 0.0 and node.online.sweep is None and node.worker is None
        watcher = topo.session()
        alphas: list[AlphaSelected] = []
        watcher.declare_subscriber(keys.alpha(run), lambda s: alphas.append(decode(AlphaSelected,
                                                                                   s.payload.to_bytes())))
        det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.0})
        for n in (sim, det, node):
            topo.start(n)
        assert wait_for(lambda: sim.applied >= 5), "decisions do not flow"
        watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.8"}, seq=1)))
        assert wait_for(lambda: bool(alphas), 30), "no AlphaSelected after the change"
        assert alphas[0].alpha == 0.0 and alphas[0].scores == {} and alphas[0].sweep_ms == 0.0
        assert node.planner.alpha == 0.0 and node.worker is None
    finally:
        topo.close()


def test_the_agent_cli_asks_for_a_sweep_with_a_sweep_option() -> None:
    from agent.cli.nodes import _daemon_alpha

    def args(**kw) -> SimpleNamespace:
        return SimpleNamespace(**{"alpha": None, "sweep_racing": None, "sweep_score": None, **kw})

    assert _daemon_alpha(args()) is None and _daemon_alpha(args(alpha="0.3")) == 0.3
    assert _daemon_alpha(args(alpha="auto")) == "auto" and _daemon_alpha(args(sweep_score="tables")) == "auto"
    with pytest.raises(ParamError, match="alpha"):
        _daemon_alpha(args(alpha="sometimes"))
