"""Every bad input a user can give the node commands: exit 2 and one line naming the field, the value and what
is accepted (no traceback, no pydantic URL, no Rust source path); the budget checked against the simulator's
published period; ``watch`` showing the simulator's verdict (late or not). Real Zenoh sessions on 127.0.0.1
(free ports, multicast scouting off)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time

import pytest

from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import Topology, free_port, wait_for
from agent.nodes.runtime import StartupError, check_endpoints, check_run, query_status, zenoh_config
from schemas import keys
from schemas.messages import Decision, NodeStatus, State
from schemas.wire import decode, encode
from simulator_node.node import SimulatorNode

INFO = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ \S+ INFO ")
NOWHERE = f"tcp/127.0.0.1:{free_port()}"  # nobody listens: commands that get past the checks fail to connect

#: (argv, environment additions, words the one error line must contain)
BAD: list[tuple[tuple[str, ...], dict[str, str], tuple[str, ...]]] = [
    (("inject", "--env", "frozenlake", "--run", "r", "--set", "p=1.5"), {}, ("set.p", "1.5", "[0.0, 1.0]")),
    (("inject", "--env", "cartpole", "--run", "r", "--set", "gravity=-3"), {}, ("set.gravity", "-3", "range")),
    (("inject", "--env", "cartpole", "--run", "r", "--set", "gravity=abc"), {}, ("set.gravity", "abc", "number")),
    (("inject", "--env", "cartpole", "--run", "r", "--set", "gravity=nan"), {}, ("set.gravity", "nan", "range")),
    (("inject", "--env", "frozenlake", "--run", "r", "--set", "slip=2"), {}, ("set.slip", "3 probabilities")),
    (("inject", "--env", "frozenlake", "--run", "r", "--set", "map=9x9"), {}, ("set.map", "fixed", "p, slip")),
    (("inject", "--env", "frozenlake", "--run", "a/b", "--set", "p=0.5"), {}, ("--run", "'a/b'", "A-Z")),
    (("inject", "--env", "frozenlake", "--run", "a b", "--set", "p=0.5"), {}, ("--run", "'a b'", "A-Z")),
    (("watch", "--run", "w*"), {}, ("--run", "'w*'", "A-Z")),
    (("simulator", "--env", "frozenlake", "--run", ""), {}, ("--run", "''", "A-Z")),
    (("agent", "--env", "frozenlake", "--run", "x/y"), {}, ("--run", "'x/y'", "A-Z")),
    (("watch", "--run", "r", "--connect", "localhost:17452"), {}, ("--connect", "'localhost:17452'", "tcp/HOST:PORT")),
    (("watch", "--run", "r"), {"ZENOH_CONNECT": "localhost:1"}, ("ZENOH_CONNECT", "'localhost:1'", "tcp/HOST:PORT")),
    (("detector", "--env", "frozenlake", "--run", "r", "--listen", "tcp/h:99999"), {}, ("--listen", "tcp/h:99999")),
    (("router", "--listen", "127.0.0.1:7447"), {}, ("--listen", "'127.0.0.1:7447'", "quic/HOST:PORT")),
    (("watch", "--run", "r", "--every", "0", "--connect", NOWHERE), {}, ("--every", "0", ">= 1")),
    (("watch", "--run", "r", "--every", "-5", "--connect", NOWHERE), {}, ("--every", "-5", ">= 1")),
    (("watch", "--run", "r", "--seconds", "-1", "--connect", NOWHERE), {}, ("--seconds", "-1", "(0, 31536000]")),
    (("watch", "--run", "r", "--seconds", "nan", "--connect", NOWHERE), {}, ("--seconds", "nan", "(0, 31536000]")),
    (("simulator", "--env", "frozenlake", "--run", "r", "--wait-for-agent", "-1"), {},
     ("--wait-for-agent", "-1", "[0, 86400]")),
    (("simulator", "--env", "frozenlake", "--run", "r", "--state-dir", "/proc/none"), {}, ("state_dir", "/proc/none")),
    (("watch", "--run", "r", "--mode", "client", "--connect", NOWHERE), {}, ("connect", NOWHERE, "router")),
]


def _errors(stderr: str) -> list[str]:
    """stderr without the lifecycle log lines (INFO)."""
    return [ln for ln in stderr.strip().splitlines() if not INFO.match(ln)]


@pytest.mark.slow
def test_every_bad_input_is_one_line_and_exit_2() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ZENOH_")}
    procs = [(argv, words, subprocess.Popen([sys.executable, "-m", "agent.cli", *argv], env={**env, **extra},
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
             for argv, extra, words in BAD]
    for argv, words, p in procs:
        out, err = p.communicate(timeout=120)
        lines = _errors(err)
        assert p.returncode == 2, (argv, p.returncode, err[-1500:])
        assert len(lines) == 1, (argv, err[-1500:])
        line = lines[0]
        assert line.startswith(f"pamcts {argv[0]}: error: "), (argv, line)
        for bad in ("Traceback", "pydantic", ".rs:", "For further information"):
            assert bad not in line, (argv, line)
        for w in words:
            assert w in line, (argv, w, line)


@pytest.mark.parametrize("run", ["ok", "A-b_9", "x" * 64])
def test_good_run_names_pass(run: str) -> None:
    assert check_run(run) == run


@pytest.mark.parametrize("run", ["", "a/b", "a b", "w*", "$x", "a?b", "a#b", "x" * 65, None])
def test_bad_run_names_name_the_pattern(run) -> None:
    with pytest.raises(ValueError, match="accepted: 1-64 characters"):
        check_run(run)


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "tcp/localhost:0", "udp/10.0.0.1:1", "tls/host.example:443",
                                "quic/h:1", "ws/h:80", "tcp/[::1]:7447", "tcp/h:1?iface=lo",
                                "unixsock-stream//tmp/z.sock"])
def test_good_endpoints_pass(ep: str) -> None:
    assert check_endpoints([ep], "--connect") == [ep]


@pytest.mark.parametrize("ep", ["localhost:1", "tcp/h", "tcp/h:65536", "tcp/h:x", "foo/h:1", "tcp/", "", "tcp/a b:1"])
def test_bad_endpoints_name_the_accepted_forms(ep: str) -> None:
    with pytest.raises(StartupError, match="accepted: tcp/HOST:PORT"):
        zenoh_config("peer", [ep], None, env={})
    with pytest.raises(StartupError, match="ZENOH_CONNECT"):
        zenoh_config(env={"ZENOH_CONNECT": f"tcp/127.0.0.1:1,{ep or 'x'}"})


@pytest.fixture
def topo():
    t = Topology()
    yield t
    t.close()


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ZENOH_")}
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True, timeout=60,
                          env=env)


def test_a_refused_inject_prints_the_simulators_reason(topo) -> None:
    sim = SimulatorNode("frozenlake", "ref1", topo.session(listen=True), mode="realtime", period_ms=20)
    topo.start(sim)
    # another environment than the world's: only the simulator can know
    p = _cli("inject", "--env", "cliffwalking", "--run", "ref1", "--connect", topo.ep, "--set", "p=0.2")
    assert p.returncode == 2, p.stderr
    assert _errors(p.stderr) == [
        "pamcts inject: error: the simulator refused change " + p.stderr.split("change ")[1].split(":")[0]
        + ": env: change for cliffwalking, this world is frozenlake"]
    p = _cli("inject", "--env", "frozenlake", "--run", "ref1", "--connect", topo.ep, "--set", "p=0.6", "--seq", "50")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["applied"] is True
    p = _cli("inject", "--env", "frozenlake", "--run", "ref1", "--connect", topo.ep, "--set", "p=0.7", "--seq", "40")
    assert p.returncode == 2 and len(_errors(p.stderr)) == 1, p.stderr
    assert "refused change 40: seq: 40 is not above the last change's seq 50" in p.stderr
    assert sim.params.p == 0.6
    st = query_status(topo.session(), "ref1", "simulator", 10.0)
    assert st is not None and st.last_change is not None and st.last_change.seq == 40
    assert not st.last_change.applied and "seq" in st.last_change.reason


def test_the_simulator_publishes_its_period_and_mode(topo) -> None:
    sim = SimulatorNode("frozenlake", "per1", topo.session(listen=True), mode="lockstep", period_ms=35)
    st = query_status(topo.session(), "per1", "simulator", 10.0)
    assert st is not None and st.period_ms == 35.0 and st.mode == "lockstep"
    sim.close()
    old = NodeStatus(run="r", node="simulator")  # an older simulator's reply (no such fields) still decodes
    assert decode(NodeStatus, encode(old)).period_ms is None


def test_a_budget_above_the_simulators_period_exits_2(topo) -> None:
    sim = SimulatorNode("frozenlake", "bud1", topo.session(listen=True), mode="realtime", period_ms=50)
    topo.start(sim)
    with pytest.raises(StartupError, match=r"budget_ms: 60.* below the simulator's period \(50 ms"):
        AgentDaemon("frozenlake", "bud1", topo.session(), budget_ms=60, sweep=None)
    p = _cli("agent", "--env", "frozenlake", "--run", "bud1", "--connect", topo.ep, "--budget-ms", "60", "--no-sweep")
    assert p.returncode == 2, p.stderr
    assert _errors(p.stderr) == [_errors(p.stderr)[0]] and _errors(p.stderr)[0].startswith(
        "pamcts agent: error: budget_ms: 60")


@pytest.mark.slow
def test_a_simulator_that_appears_later_has_the_budget_clamped_below_its_period(topo) -> None:
    agent = AgentDaemon("frozenlake", "bud2", topo.session(listen=True), budget_ms=30, sweep=None,
                        recover_timeout_s=0.2)
    topo.start(agent)
    assert agent.budget.ms == 30
    sim = SimulatorNode("frozenlake", "bud2", topo.session(), mode="realtime", period_ms=20)
    topo.start(sim)
    assert wait_for(lambda: agent.budget.ms == 10.0), agent.budget
    assert agent.budget_ms == 30  # the configured value, back when a simulator's period allows it


@pytest.mark.slow
def test_watch_shows_the_simulators_verdict_not_the_agents_deadline(topo) -> None:
    """A fake agent answers every other step too late (yet claims deadline_met): watch says LATE for those."""
    run, period = "late1", 40
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="realtime", period_ms=period)
    agent_session = topo.session()
    states: list[State] = []

    def on_state(sample) -> None:
        s = decode(State, sample.payload.to_bytes())
        states.append(s)
        if s.terminated or s.truncated:
            return
        d = Decision(run=run, episode=s.episode, step=s.step, action=(s.step % 4), alpha=0.5, g_values=[],
                     iterations=1, decision_ms=1.0, deadline_met=True, params_version=0)

        def send() -> None:
            if s.step % 2:
                time.sleep(2.5 * period / 1000)  # past the next tick: the simulator applies its fallback
            try:
                agent_session.put(keys.decision(run), encode(d))
            except Exception:  # the session closed at the end of the test
                pass
        threading.Thread(target=send, daemon=True).start()

    agent_session.declare_subscriber(keys.state(run), on_state)
    watch = subprocess.Popen([sys.executable, "-m", "agent.cli", "watch", "--run", run, "--connect", topo.ep,
                              "--every", "1", "--seconds", "4"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env={k: v for k, v in os.environ.items() if not k.startswith("ZENOH_")})
    time.sleep(1.5)  # the watcher subscribes (its start-up imports)
    topo.start(sim)
    out, err = watch.communicate(timeout=60)
    assert watch.returncode == 0, err
    rows = [line.split() for line in out.splitlines()[1:] if line[:1] == " " and not line.lstrip().startswith("*")]
    met = {(int(r[0]), int(r[1])): r[6] for r in rows if len(r) >= 8}
    assert any(v == "yes" for v in met.values()) and any(v == "LATE" for v in met.values()), out
    for (ep, step), v in met.items():
        if v != "?":
            assert v == ("LATE" if step % 2 else "yes") or step == 0 and v == "LATE", (ep, step, v, out)
    # the states themselves carry it: the state after an odd step is late (the fallback was applied)
    after = [s for s in states if s.action is not None]
    assert any(s.late for s in after) and any(not s.late for s in after)
    assert sim.misses > 0


def test_a_peer_connect_to_a_dead_port_is_warned_about() -> None:
    """Peer mode: Zenoh retries an endpoint where nothing listens in silence; the command says so once."""
    from agent.nodes.harness import free_port

    dead = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.run([sys.executable, "-m", "agent.cli", "watch", "--run", "r", "--connect", dead, "--seconds", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and f"nothing listens at {dead}" in r.stderr, r.stderr
    from agent.nodes.runtime import peer_endpoints

    assert peer_endpoints("client", [dead]) == [] and peer_endpoints(None, None, {"ZENOH_CONNECT": dead}) == [dead]
