"""Record, replay and report: a lockstep run over real Zenoh sessions (127.0.0.1, free ports) to MCAP."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from agent.cli import main
from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import Topology, wait_for
from agent.nodes.recording import Recorder, Replayer, read_recording, rewrite
from agent.nodes.recording_report import FIGURES, format_summary, summarize
from agent.nodes.redecide import redecide
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import ChangeCommand, State
from schemas.wire import encode
from simulator_node.node import SimulatorNode

RUN = "recA"


def _kinds(rec) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in rec.messages:
        out[m.kind] = out.get(m.kind, 0) + 1
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> str:
    """A lockstep FrozenLake run (simulator, detector, agent) with one change, recorded to MCAP."""
    path = str(tmp_path_factory.mktemp("rec") / "run.mcap")
    topo = Topology()
    try:
        sim = SimulatorNode("frozenlake", RUN, topo.session(listen=True), mode="lockstep")
        det = DetectorNode("frozenlake", RUN, topo.session(), sigma={"p": 0.02}, seed=3)
        rec = Recorder(topo.session(), RUN, path, status_every_s=0.5)
        agent = AgentDaemon("frozenlake", RUN, topo.session(), budget_ms=4, alpha=0.5, sweep=None, seed=7)
        control = topo.session()
        for n in (sim, det, agent):
            topo.start(n)
        assert wait_for(lambda: sim.applied >= 40), "decisions do not flow"
        control.put(keys.change(RUN), encode(ChangeCommand(run=RUN, env="frozenlake", set={"p": "0.8"}, seq=1)))
        assert wait_for(lambda: agent.version > 0 and sim.applied >= 120)
        topo.stop.set()
        for t in topo.threads:
            t.join(5)
        time.sleep(0.3)  # what is in flight reaches the recorder
        rec.close()
    finally:
        topo.close()
    return path


def _decisions(rec) -> list[tuple]:
    return [(m.episode, m.step, m.action, m.alpha, m.g_values, m.iterations, m.params_version)
            for _, m in rec.decoded("decision")]


@pytest.mark.slow
def test_the_recording_holds_every_topic_with_times_and_metadata(recorded: str) -> None:
    rec = read_recording(recorded)
    assert rec.run == RUN and rec.env == "frozenlake" and not rec.truncated
    meta = rec.metadata["pamcts"]
    assert meta["pamcts_version"] and meta["start_time"] and meta["run"] == RUN
    kinds = _kinds(rec)
    for kind in ("state", "decision", "true_params", "param_estimate", "change", "liveliness", "node_status"):
        assert kinds.get(kind, 0) >= 1, kinds
    assert kinds["decision"] >= 100
    for r, s in rec.decoded("state"):
        assert r.publish_ns == int(s.wall_time * 1e9) and r.log_ns >= r.publish_ns - 10**9
    from mcap.reader import make_reader

    with open(recorded, "rb") as f:  # the mcap library's own seeking reader: summary, schemas, channels
        summary = make_reader(f).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    state = topics[keys.state(RUN)]
    assert state.message_encoding == "msgpack" and summary.schemas[state.schema_id].name == "pamcts.State"
    assert summary.schemas[state.schema_id].encoding == "jsonschema"
    assert summary.statistics.message_count == len(rec.messages)


@pytest.mark.slow
def test_a_recorded_run_replays_to_the_same_decisions(recorded: str, tmp_path: Path) -> None:
    rec = read_recording(recorded)
    again = str(tmp_path / "again.mcap")
    topo = Topology()
    try:
        player_session = topo.session(listen=True)
        recorder = Recorder(topo.session(), "recB", again, status_every_s=0)
        time.sleep(0.5)  # the recorder's subscription reaches the replaying peer
        player = Replayer(player_session, rec, "recB", speed=None)
        result = player.serve(threading.Event())
        time.sleep(0.5)
        player.close()
        recorder.close()
    finally:
        topo.close()
    assert result["replayed"] == len(rec.messages)
    rec2 = read_recording(again)
    assert rec2.run == "recB"
    assert _decisions(rec2) == _decisions(rec)  # the same actions, Ḡ and iterations, in the same order
    assert all(m.run == "recB" for _, m in rec2.decoded("decision"))
    for kind in ("state", "decision", "true_params", "param_estimate", "change"):
        assert [r.data for r in rec2.messages if r.kind == kind] == \
            [rewrite(r, RUN, "recB")[1] for r in rec.messages if r.kind == kind], kind


def test_re_deciding_the_recorded_states_gives_the_same_actions(recorded: str) -> None:
    res = redecide(read_recording(recorded), seed=7)
    assert res["decisions"] >= 100 and res["no_state"] == 0 and res["unknown_version"] == 0
    assert res["same_action"] == res["decisions"], res["mismatches"]
    assert res["same_g"] == res["decisions"]
    # another search is told apart (the agent's Bellman search converges to the same Ḡ whatever the seed on
    # this small map; the paper's sampled-rollout search does not)
    other = redecide(read_recording(recorded), seed=7, preset="paper")
    assert other["same_g"] < other["decisions"]


def test_replay_keeps_the_recorded_pace(recorded: str) -> None:
    rec = read_recording(recorded)
    span = (rec.messages[-1].log_ns - rec.messages[0].log_ns) / 1e9
    topo = Topology()
    try:
        player = Replayer(topo.session(listen=True), rec, "recC", speed=4.0)
        result = player.serve(threading.Event())
        player.close()
    finally:
        topo.close()
    assert result["replayed"] == len(rec.messages) and result["wall_s"] >= 0.95 * span / 4


@pytest.mark.slow
def test_report_writes_the_figures_and_a_summary(recorded: str, tmp_path: Path, capsys) -> None:
    rec = read_recording(recorded)
    s = summarize(rec)
    assert s["decisions"] == len(rec.decoded("decision")) and s["e2e_ms_p99"] is not None
    assert [p["version"] for p in s["true_params"]] == [0, 1] and s["episodes"] >= 1
    assert "frozenlake" in format_summary(s)
    copy = str(tmp_path / "run.json.mcap")
    assert main(["report", recorded, "--out", str(tmp_path / "figs"), "--json", "--foxglove", copy]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    files = res["figures"]
    assert [Path(f).name for f in files] == list(FIGURES)
    assert all(Path(f).stat().st_size > 10_000 and Path(f).read_bytes()[:4] == b"\x89PNG" for f in files)
    from mcap.reader import make_reader

    with open(copy, "rb") as f:  # the JSON copy: the same messages, JSON-encoded, with the same schemas
        got = [(s.name, c.message_encoding, json.loads(m.data)) for s, c, m in make_reader(f).iter_messages()
               if c.topic == keys.decision(RUN)]
    assert res["foxglove"]["messages"] == len(rec.messages)
    assert got == [("pamcts.Decision", "json", d.model_dump(mode="json")) for _, d in rec.decoded("decision")]


def test_demo_takes_record() -> None:
    from agent.cli import build_parser
    from agent.cli.record import demo_record_kwargs

    args = build_parser().parse_args(["demo", "--record", "demo.mcap"])
    kw = demo_record_kwargs(args.record)
    assert kw["record"] == "demo.mcap" and kw["record_schemas"]["state"]["x-pamcts-key"] == "pamcts/{run}/sim/state"
    assert demo_record_kwargs(None) == {}


def test_a_recording_cut_short_is_read_up_to_the_cut(recorded: str, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    full = read_recording(recorded)
    with open(recorded, "rb") as f:
        last = make_reader(f).get_summary().chunk_indexes[-1]
    cut = tmp_path / "cut.mcap"  # as if the recorder was killed while writing its last chunk
    cut.write_bytes(Path(recorded).read_bytes()[: last.chunk_start_offset + last.chunk_length // 2])
    rec = read_recording(str(cut))
    assert rec.truncated and rec.run == RUN and 0 < len(rec.messages) < len(full.messages)


def test_bad_inputs_exit_2_naming_the_field(tmp_path: Path, capsys) -> None:
    from mcap.writer import Writer

    text = tmp_path / "notes.mcap"
    text.write_text("not an mcap file\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp_path / "foreign.mcap"
    with foreign.open("wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    cases = [
        (["report", str(tmp_path / "missing.mcap")], "recording: ", "no such file"),
        (["report", str(text)], "recording: ", "not an MCAP file"),
        (["report", str(foreign)], "recording: ", "not a pamcts recording"),
        (["report", str(empty)], "recording: ", "is empty (0 bytes)"),
        (["replay", str(foreign), "--run", "x", "--speed", "0"], "--speed", "(0, 10000]"),
        (["replay", str(tmp_path / "missing.mcap"), "--run", "x"], "recording", "no such file"),
        (["replay", str(foreign), "--run", "a/b"], "--run", "not a valid run name"),
        (["record", "--run", "x", "--out", str(tmp_path / "r.mcap"), "--seconds", "-1"], "--seconds", "(0,"),
        (["record", "--run", "x", "--out", str(tmp_path / "no" / "dir" / "r.mcap"), "--seconds", "1"], "--out",
         "No such file"),
    ]
    for argv, field, why in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert field in err and why in err and "Traceback" not in err, (argv, err)


def test_the_record_command_finalizes_the_file_on_sigterm(tmp_path: Path) -> None:
    topo = Topology()
    out = tmp_path / "sig.mcap"
    try:
        pub = topo.session(listen=True)
        p = subprocess.Popen([sys.executable, "-m", "agent.cli", "record", "--run", "sig1", "--connect", topo.ep,
                              "--out", str(out), "--status-every", "0"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        try:
            assert "recording run sig1" in p.stderr.readline()
            time.sleep(0.5)
            for step in range(20):
                s = State(run="sig1", episode=0, step=step, env="frozenlake", observation=[0.0], reward=0.0,
                          terminated=False, truncated=False, wall_time=time.time())
                pub.put(keys.state("sig1"), encode(s), congestion_control=zenoh.CongestionControl.BLOCK)
            pub.put(keys.state("sig1"), b"\xc1 not msgpack")
            assert wait_for(lambda: out.stat().st_size > 0, 5)
            time.sleep(0.5)
            p.send_signal(signal.SIGTERM)
            assert p.wait(10) == 0, p.stderr.read()
        finally:
            if p.poll() is None:
                p.kill()
    finally:
        topo.close()
    rec = read_recording(str(out))
    assert not rec.truncated and rec.run == "sig1"
    assert [m.step for _, m in rec.decoded("state")] == list(range(20))
    assert len([m for m in rec.messages if m.kind == "state"]) == 21  # the malformed one too, as received
    assert rec.metadata["pamcts.summary"]["invalid"] == '{"decode": 1}'
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_record_and_replay_take_the_run_config(tmp_path: Path) -> None:
    from agent.cli import build_parser
    from agent.cli.config import parse_args

    cfg = tmp_path / "run.toml"
    cfg.write_text('run = "lake"\n[zenoh]\nconnect = ["tcp/127.0.0.1:7447"]\n')
    args = parse_args(build_parser(), ["record", "--out", "x.mcap", "--config", str(cfg)])
    assert args.run == "lake" and args.connect == ["tcp/127.0.0.1:7447"]
    # replay's --run is the new name: never the recorded run's name from the config
    args = parse_args(build_parser(), ["replay", "x.mcap", "--run", "again", "--config", str(cfg)])
    assert args.run == "again" and args.connect == ["tcp/127.0.0.1:7447"]
    with pytest.raises(SystemExit):
        parse_args(build_parser(), ["replay", "x.mcap", "--config", str(cfg)])


def test_a_recording_started_late_holds_the_params_in_force(topo, tmp_path: Path) -> None:
    """The simulator's TrueParams and the detector's estimate were published before the recorder joined: it asks
    their queryables at its start and records the replies on their topics."""
    from schemas.messages import ParamEstimate, TrueParams
    from schemas.wire import decode, encode
    from simulator_node.node import SimulatorNode

    run = "late-rec"
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", lockstep_timeout_s=0.02)
    det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.0})
    topo.start(sim)
    topo.start(det)
    topo.session().put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.6"}, seq=1)))
    assert wait_for(lambda: det.latest is not None and sim.params.p == 0.6)
    rec = Recorder(topo.session(), run, str(tmp_path / "late.mcap"), status_every_s=0)
    time.sleep(0.3)
    rec.close()
    got = read_recording(str(tmp_path / "late.mcap"))
    true = [decode(TrueParams, m.data) for m in got.messages if m.topic == keys.true_params(run)]
    est = [decode(ParamEstimate, m.data) for m in got.messages if m.topic == keys.estimate(run)]
    assert true and true[0].params["slip"][0] == 0.6 and true[0].version == sim.version
    assert est and est[0].params["slip"][0] == 0.6
