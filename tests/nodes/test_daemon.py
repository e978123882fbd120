"""The three nodes over real Zenoh sessions on 127.0.0.1 (free ports, multicast scouting off)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import msgpack
import pytest
from node_helpers import SMALL_SWEEP, cli_run

from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import free_port, node_status, wait_for, wait_for_port
from agent.nodes.runtime import StartupError, open_session, zenoh_config
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, Decision, ParamEstimate, State, TrueParams
from schemas.wire import decode, encode
from simulator_node.node import SimulatorNode

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes


@pytest.mark.parametrize("racing,score", [(None, "episodes"), (2.0, "episodes"), (None, "tables")])
@pytest.mark.slow
def test_lockstep_run_with_a_change_and_an_alpha_sweep(topo, racing: float | None, score: str) -> None:
    run = {(None, "episodes"): "lock1", (2.0, "episodes"): "lock1race", (None, "tables"): "lock1tab"}[racing, score]
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", episodes=None)
    det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.02})
    # the sweep pruned by halving or by racing, or scored on the tables
    sweep = {**SMALL_SWEEP, "racing": racing, "max_episodes": 8, "score": score, "searches": 8}
    agent = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5, sweep=sweep, alpha="auto")
    watcher = topo.session()
    alphas: list[AlphaSelected] = []
    watcher.declare_subscriber(keys.alpha(run), lambda s: alphas.append(decode(AlphaSelected, s.payload.to_bytes())))
    for n in (sim, det, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 10), "decisions do not flow"
    watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.8"}, seq=1)))
    assert wait_for(lambda: agent.version > 0), "the agent never got the new estimate"
    assert abs(agent.params.p - 0.8) < 0.2 and sim.params.p == 0.8
    assert agent.estimate_seq == det.seq and agent.version == sim.version == 1  # the simulator's version
    assert det.latest.true_version == sim.version == 1  # and the estimate names the true params it follows
    assert wait_for(lambda: bool(alphas), 60), "no AlphaSelected"
    assert alphas[0].params_version == agent.version and alphas[0].alpha in (0.0, 0.5, 1.0)
    assert wait_for(lambda: agent.alpha == alphas[0].alpha)
    st = node_status(watcher, run, "agent")
    assert st.params_version == agent.version and st.decisions > 0
    assert node_status(watcher, run, "simulator").params_version == 1


def test_bad_messages_are_counted_and_the_agent_keeps_deciding(topo) -> None:
    run = "bad1"
    sim = SimulatorNode("cliffwalking", run, topo.session(listen=True), mode="lockstep")
    agent = AgentDaemon("cliffwalking", run, topo.session(), budget_ms=5, sweep=None)
    attacker = topo.session()
    for n in (sim, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 5)
    good = State(run=run, episode=0, step=0, env="cliffwalking", observation=[36.0], reward=0.0, terminated=False,
                 truncated=False, wall_time=0.0).model_dump(mode="json")
    payloads = [b"", b"\xc1\x00garbage", msgpack.packb([1, 2]), msgpack.packb({**good, "schema_version": 9}),
                msgpack.packb({**good, "observation": [float("nan")]}), msgpack.packb({**good, "env": "pong"}),
                msgpack.packb({**good, "step": "zero"}), b"x" * 70_000,
                msgpack.packb({**good, "env": "cartpole"}), msgpack.packb({**good, "run": "other"})]
    import zenoh

    for p in payloads:  # BLOCK: the default DROP may shed a 70 kB payload on a loaded machine
        attacker.put(keys.state(run), p, congestion_control=zenoh.CongestionControl.BLOCK)
    est_bad = msgpack.packb({"schema_version": 1, "kind": "param_estimate", "run": run, "env": "cliffwalking",
                             "params": {"p": 1.5}, "sigma": {}, "source": "noise-model", "seq": 1, "wall_time": 0.0})
    attacker.put(keys.estimate(run), est_bad)
    before = sim.applied
    reasons = ("empty", "decode", "not-a-map", "schema-version", "validation", "oversized", "wrong-env", "wrong-run")
    assert wait_for(lambda: all(node_status(attacker, run, "agent").rejected.get(r, 0) >= 1 for r in reasons)), \
        node_status(attacker, run, "agent").rejected
    assert agent.version == 0  # the bad estimate changed nothing
    assert wait_for(lambda: sim.applied > before + 5), "the agent stopped deciding"


@pytest.mark.slow
def test_hostile_decisions_and_changes_change_nothing(topo) -> None:

    run = "hostile1"
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", lockstep_timeout_s=0.2)
    det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.0})
    attacker = topo.session()
    for n in (sim, det):
        topo.start(n)
    assert wait_for(lambda: sim.misses >= 2)  # nobody decides: lock-step falls back after its timeout

    def decision(**kw) -> bytes:
        base = dict(run=run, episode=sim.episode, step=sim.world.t, action=1, alpha=0.5, g_values=[None] * 4,
                    iterations=1, decision_ms=1.0, deadline_met=True, params_version=0)
        base.update(kw)
        return encode(Decision(**base))

    attacker.put(keys.decision(run), decision(step=10**6))  # a step that does not exist
    attacker.put(keys.decision(run), decision(episode=10**6))
    attacker.put(keys.decision(run), decision(action=7))  # FrozenLake has 4 actions
    attacker.put(keys.decision(run), b"\x00\x01")
    change = ChangeCommand(run=run, env="frozenlake", set={"p": "0.5"}, seq=10)
    attacker.put(keys.change(run), encode(change))
    assert wait_for(lambda: sim.version == 1)
    attacker.put(keys.change(run), encode(change))  # duplicate
    attacker.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.9"}, seq=5)))
    attacker.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.9"}, seq=10**15)))
    attacker.put(keys.change(run), encode(ChangeCommand(run=run, env="cartpole", set={"gravity": "1"}, seq=11)))
    attacker.put(keys.true_params(run), b"garbage")
    want = {"unknown-step": 1, "stale-decision": 1, "bad-action": 1, "decode": 1, "old-seq": 2, "future-seq": 1,
            "wrong-env": 1}
    assert wait_for(lambda: all(sim.core.rejected.get(k, 0) >= v for k, v in want.items())), sim.core.rejected
    assert sim.version == 1 and sim.params.p == 0.5  # only the one good change was applied
    assert wait_for(lambda: det.core.rejected.get("decode", 0) >= 1)
    before = sim.misses
    assert wait_for(lambda: sim.misses > before + 2)  # and the world keeps running


@pytest.mark.slow
def test_restarted_agent_recovers_the_estimate(topo) -> None:
    run = "rec1"
    det_session = topo.session(listen=True)
    det = DetectorNode("cartpole", run, det_session, sigma={"gravity": 0.0})
    topo.start(det)
    pub = topo.session()

    lake = {"slip": [0.5, 0.25, 0.25]}
    pub.put(keys.true_params(run), encode(TrueParams(run=run, env="frozenlake", params=lake, version=1,
                                                     wall_time=0.0)))  # wrong env: rejected
    pub.put(keys.true_params(run), encode(TrueParams(run=run, env="cartpole", params={"gravity": 20.0}, version=1,
                                                     wall_time=0.0)))
    assert wait_for(lambda: det.latest is not None)
    replies = [r for r in pub.get(keys.estimate(run), timeout=1.0) if r.ok is not None]
    est = decode(ParamEstimate, replies[0].ok.payload.to_bytes())
    assert est.params["gravity"] == 20.0 and est.seq == det.seq > 0
    assert det.core.rejected["wrong-env"] == 1
    # an agent (re)started now asks for the latest estimate and plans on it before any new change
    agent = AgentDaemon("cliffwalking", run, topo.session(), budget_ms=5, sweep=None)
    topo.nodes.append(agent)
    assert agent.core.rejected["wrong-env"] == 1  # a cartpole estimate is not for a cliff agent
    lake = DetectorNode("frozenlake", "rec2", topo.session(), sigma={"p": 0.0})
    topo.start(lake)
    pub.put(keys.true_params("rec2"), encode(TrueParams(run="rec2", env="frozenlake",
                                                        params={"slip": [0.5, 0.25, 0.25]}, version=1, wall_time=0.0)))
    assert wait_for(lambda: lake.latest is not None)
    fresh = AgentDaemon("frozenlake", "rec2", topo.session(), budget_ms=5, sweep=None)
    topo.start(fresh)
    assert wait_for(lambda: fresh.estimate_seq == lake.seq) and fresh.params.p == 0.5


def test_estimate_mode_detects_a_gravity_change_from_transitions(topo) -> None:
    run = "est1"
    sim = SimulatorNode("cartpole", run, topo.session(listen=True), mode="lockstep")
    det = DetectorNode("cartpole", run, topo.session(), mode="estimate")
    agent = AgentDaemon("cartpole", run, topo.session(), budget_ms=3, sweep=None, alpha=0.5)
    watcher = topo.session()
    for n in (sim, det, agent):
        topo.start(n)
    assert wait_for(lambda: sim.applied >= 20)
    assert det.seq == 0  # no change, no announcement
    watcher.put(keys.change(run), encode(ChangeCommand(run=run, env="cartpole", set={"gravity": "20"}, seq=1)))
    assert wait_for(lambda: agent.version > 0), "no transition estimate reached the agent"
    assert abs(agent.params.gravity - 20.0) < 1e-6 and det.latest.source == "transition-estimate"


def test_node_honours_a_zenoh_config_file(tmp_path, monkeypatch) -> None:
    import json

    port = free_port()
    cfg = tmp_path / "zenoh.json5"
    cfg.write_text(json.dumps({"mode": "peer", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                               "scouting": {"multicast": {"enabled": False}}}))
    monkeypatch.setenv("ZENOH_CONFIG", str(cfg))
    listener = open_session(zenoh_config())
    try:
        monkeypatch.delenv("ZENOH_CONFIG")
        other = open_session(zenoh_config("peer", [f"tcp/127.0.0.1:{port}"], None))
        try:
            got = []
            other.declare_subscriber("cfg/test", lambda smp: got.append(smp.payload.to_bytes()))
            time.sleep(0.3)
            listener.put("cfg/test", b"hi")
            assert wait_for(lambda: got == [b"hi"], 5)
        finally:
            other.close()
    finally:
        listener.close()
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(StartupError, match="bad.json5"):
        zenoh_config(config_file=str(bad))


def test_budget_must_be_below_the_period(topo) -> None:
    with pytest.raises(StartupError, match="below"):
        AgentDaemon("frozenlake", "b1", topo.session(listen=True), budget_ms=50, period_ms=50)


def test_realtime_mode_applies_fallback_on_misses(topo) -> None:
    sim = SimulatorNode("frozenlake", "rt1", topo.session(listen=True), mode="realtime", period_ms=10)
    topo.start(sim)
    assert wait_for(lambda: sim.misses >= 5)  # nobody decides: every tick is a miss, the world keeps going
    assert sim.applied == 0


@pytest.mark.slow
def test_startup_errors_exit_2() -> None:
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    try:
        p = cli_run("simulator", "--env", "frozenlake", "--run", "x", "--listen", f"tcp/127.0.0.1:{port}")
        assert p.returncode == 2 and "in use" in p.stderr
    finally:
        busy.close()
    p = cli_run("simulator", "--env", "frozenlake", "--run", "x", "--period-ms", "20", "--agent-budget-ms", "20")
    assert p.returncode == 2 and "below" in p.stderr
    p = cli_run("agent", "--env", "frozenlake", "--run", "x", "--budget-ms", "60", "--period-ms", "50")
    assert p.returncode == 2 and "below" in p.stderr
    p = cli_run("agent", "--env", "frozenlake", "--run", "x", "--sweep-racing", "0")
    assert p.returncode == 2 and "racing" in p.stderr and "(0, inf)" in p.stderr
    p = cli_run("agent", "--env", "cartpole", "--run", "x", "--sweep-score", "tables")
    assert p.returncode == 2 and "score" in p.stderr and "tabular" in p.stderr
    p = cli_run("agent", "--env", "frozenlake", "--run", "x", "--sweep-score", "tables", "--sweep-racing", "2")
    assert p.returncode == 2 and "racing" in p.stderr


@pytest.mark.parametrize("topology", ["peer", "router"])
@pytest.mark.slow
def test_demo_end_to_end(topology: str) -> None:
    """Spawned processes, a change injected, estimate, model version bumped, α sweep, new α published."""
    import json

    p = subprocess.run([sys.executable, "-m", "agent.cli", "demo", "--env", "frozenlake", "--duration", "12",
                        "--topology", topology, "--run", f"e2e{topology}", "--json-summary"],
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["changes_applied"] == 1 and r["alpha_selections"] >= 1 and r["alpha_after"] is not None
    assert r["decisions"] > 20
    reasons = {k for by in r["rejected_by_node"].values() for k in by}
    assert reasons <= {"stale-decision"}, reasons  # nothing malformed; a late decision may be refused
    # every non-terminal state answered by a decision (or dropped as superseded, counted)
    terminal = r["episodes"]
    assert r["decisions"] + r["dropped_states"] >= r["states"] - terminal - 2
    left = subprocess.run(["pgrep", "-f", f"agent.cli .*--run e2e{topology}"], capture_output=True, text=True)
    assert left.stdout.strip() == "", "orphan node processes"


@pytest.mark.slow
def test_bad_checkpoints_and_unreachable_router_exit_2(tmp_path) -> None:
    garbage = tmp_path / "bad.pt"
    garbage.write_bytes(b"not a checkpoint")
    (tmp_path / "bad.json").write_text("{}")
    for ckpt, needle in ((str(tmp_path / "missing.pt"), "not found"), (str(garbage), "bad"),
                         ("agent/checkpoints/dqn_cartpole.pt", "cartpole")):
        p = cli_run("agent", "--env", "frozenlake", "--run", "x", "--checkpoint", ckpt)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
    p = cli_run("agent", "--env", "frozenlake", "--run", "x", "--mode", "client", "--connect",
             f"tcp/127.0.0.1:{free_port()}")
    assert p.returncode == 2 and "connect" in p.stderr


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.slow
def test_nodes_exit_0_within_a_second_of_a_signal(sig: str) -> None:
    import signal

    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = [subprocess.Popen([sys.executable, "-m", "agent.cli", "simulator", "--env", "frozenlake", "--run", "sg",
                               "--listen", ep], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)]
    wait_for_port(ep)
    for node in ("detector", "agent"):
        procs.append(subprocess.Popen([sys.executable, "-m", "agent.cli", node, "--env", "frozenlake", "--run", "sg",
                                       "--connect", ep], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    watcher = open_session(zenoh_config("peer", [ep], None))
    try:
        up = wait_for(lambda: any(r.ok is not None for r in watcher.liveliness().get(
            keys.alive("sg", "agent"), timeout=0.5)), 60)
        if up:
            watcher.put(keys.change("sg"), encode(ChangeCommand(run="sg", env="frozenlake", set={"p": "0.5"}, seq=1)))
            time.sleep(1.0)  # the agent's α sweep process is running now
    finally:
        watcher.close()
    if not up:  # no orphans left for the next tests
        for p in procs:
            p.kill()
            p.wait()
        pytest.fail("agent never came up")
    for node, p in zip(("simulator", "detector", "agent"), procs, strict=True):
        t0 = time.monotonic()
        p.send_signal(getattr(signal, sig))
        rc = p.wait(10)
        assert rc == 0, p.stderr.read()[-1000:]
        assert time.monotonic() - t0 < 1.5
        summary = json.loads(p.stdout.read().strip().splitlines()[-1])  # each node's last line: its summary
        assert summary["node"] == node and summary.get("decisions", summary.get("estimates")) is not None
    left = subprocess.run(["pgrep", "-f", "agent.cli .*--run sg"], capture_output=True, text=True)
    assert left.stdout.strip() == ""


@pytest.mark.slow
def test_inject_confirms_the_change_or_says_why_not(topo) -> None:
    import json

    sim = SimulatorNode("frozenlake", "inj1", topo.session(listen=True), mode="realtime", period_ms=20)
    topo.start(sim)
    p = cli_run("inject", "--env", "frozenlake", "--run", "inj1", "--connect", topo.ep, "--set", "p=0.7")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["applied"] and out["params"]["slip"][0] == 0.7 and sim.params.p == 0.7
    p = cli_run("inject", "--env", "frozenlake", "--run", "nobody", "--connect", topo.ep, "--set", "p=0.7")
    assert p.returncode == 2 and "no simulator" in p.stderr
    p = cli_run("inject", "--env", "frozenlake", "--run", "inj1", "--connect", topo.ep, "--set", "p=1.7")
    assert p.returncode == 2 and "p" in p.stderr
