"""What the nodes keep across a restart (--state-dir): the simulator's params, version and last change; the
agent's α per params."""

from __future__ import annotations

import json
import threading

import pytest
from node_helpers import SMALL_SWEEP

from agent.models import ParamError
from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import wait_for
from agent.nodes.persist import StateFile
from agent.nodes.runtime import StartupError
from agent.seeding import params_key
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand
from schemas.wire import decode, encode
from simulator_node.node import SimulatorNode


def _serve(node) -> tuple[threading.Event, threading.Thread]:
    """Serve ``node`` on a thread of its own, stopped apart from the topology's nodes."""
    stop = threading.Event()
    t = threading.Thread(target=node.serve, args=(stop,), daemon=True)
    t.start()
    return stop, t


def _stop(node, served: tuple[threading.Event, threading.Thread]) -> None:
    served[0].set()
    served[1].join(5)
    node.close()


def test_a_restarted_simulator_keeps_the_operators_change(topo, tmp_path) -> None:
    run = "persist-sim"
    pub = topo.session(listen=True)  # outlives the first simulator, whose session closes with it
    sim = SimulatorNode("frozenlake", run, topo.session(), mode="lockstep", lockstep_timeout_s=0.02,
                        state_dir=str(tmp_path))
    served = _serve(sim)
    pub.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.7"}, seq=5)))
    assert wait_for(lambda: sim.params.p == 0.7), "the change was not applied"
    version = sim.version
    _stop(sim, served)
    kept = json.loads((tmp_path / f"simulator-{run}.json").read_text())
    assert kept["version"] == version and kept["last_change_seq"] == 5 and kept["sets"]["p"] == "0.7"

    again = SimulatorNode("frozenlake", run, topo.session(), mode="lockstep", lockstep_timeout_s=0.02,
                          state_dir=str(tmp_path))
    topo.start(again)
    assert again.params.p == 0.7 and again.version == version  # not back at p = 1, version 0
    pub.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.9"}, seq=5)))
    assert wait_for(lambda: again.core.rejected.get("old-seq", 0) == 1), "a replayed change was taken"
    assert again.params.p == 0.7


def test_a_state_file_of_another_env_or_unreadable_is_not_taken(topo, tmp_path) -> None:
    StateFile(tmp_path, "simulator", "x").save({"env": "cartpole", "sets": {}, "version": 3, "last_change_seq": 1})
    with pytest.raises(StartupError, match="state_dir: .* holds env 'cartpole'"):
        SimulatorNode("frozenlake", "x", topo.session(listen=True), mode="lockstep", state_dir=str(tmp_path))
    (tmp_path / "simulator-y.json").write_text("{not json")
    sim = SimulatorNode("frozenlake", "y", topo.session(), mode="lockstep", state_dir=str(tmp_path))
    topo.nodes.append(sim)
    assert sim.version == 0 and (tmp_path / "simulator-y.json.corrupt").exists()  # moved aside, flags used
    (tmp_path / "file").write_text("")
    with pytest.raises(ParamError, match="state_dir"):
        StateFile(tmp_path / "file", "simulator", "z")


@pytest.mark.slow  # two α sweeps
def test_a_restarted_agent_takes_up_the_alpha_it_chose(topo, tmp_path) -> None:
    run = "persist-agent"
    # a short lockstep wait: while no agent runs the world steps on, and it stops within the topology's join
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", lockstep_timeout_s=0.2,
                        state_dir=str(tmp_path))
    det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.0})
    topo.start(sim)
    topo.start(det)
    alphas: list[AlphaSelected] = []
    watcher = topo.session()
    watcher.declare_subscriber(keys.alpha(run), lambda s: alphas.append(decode(AlphaSelected, s.payload.to_bytes())))
    sweep = {**SMALL_SWEEP, "max_episodes": 8, "searches": 8}
    agent = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto",
                        state_dir=str(tmp_path))
    served = _serve(agent)
    assert wait_for(lambda: sim.applied >= 5), "decisions do not flow"
    watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.8"}, seq=1)))
    assert wait_for(lambda: any(a.params_version == sim.version == 1 for a in alphas), 60), "no sweep"
    alpha, params = agent.alpha, agent.params
    _stop(agent, served)
    kept = json.loads((tmp_path / f"agent-{run}.json").read_text())
    assert kept["env"] == "frozenlake" and kept["chosen"][params_key(params)] == alpha

    again = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto",
                        state_dir=str(tmp_path))
    topo.start(again)
    assert wait_for(lambda: again.estimate_seq == det.seq, 10)  # the estimate in force, recovered
    assert again.version == 1  # and its version, the simulator's
    assert again.params == params
    assert again.alpha == alpha and again.online.pending is None  # its α taken up: no sweep runs
