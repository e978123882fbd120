"""``pamcts dashboard``: its aggregation, its feed on a real Zenoh session, and the page in headless Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest
from node_helpers import SMALL_SWEEP

from agent.cli import main
from agent.nodes.daemon import AgentDaemon
from agent.nodes.dashboard import Feed, RunView
from agent.nodes.demo import start_dashboard
from agent.nodes.harness import Topology, stop_children, wait_for
from change_detector.node import DetectorNode
from schemas import keys
from schemas.messages import AlphaSelected, ChangeCommand, Decision, NodeStatus, ParamEstimate, State, TrueParams
from schemas.wire import encode
from simulator_node.node import SimulatorNode

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
INSTALL = "apt-get update && apt-get install -y chromium"
CHARTS = ("c-rate", "c-action", "c-iters", "c-latency", "c-misses", "c-returns", "c-sweep", "latest")


def _state(ep: int, step: int, reward: float = 0.0, version: int = 0, done: bool = False, late: bool = False):
    return State(run="r", episode=ep, step=step, env="frozenlake", observation=[0.0],
                 action=None if step == 0 else 1, params_version=version, late=late, reward=reward,
                 terminated=done, truncated=False, wall_time=0.0)


def _decision(ep: int, step: int, met: bool = True) -> Decision:
    return Decision(run="r", episode=ep, step=step, action=2, alpha=0.5, q_values=[0.1, 0.2, 0.3, 0.4],
                    g_values=[0.5, None, 0.7, 0.8], iterations=100, decision_ms=4.0, deadline_met=met,
                    params_version=0)


def test_run_view_counts_returns_per_version_latency_and_links_each_change() -> None:
    v = RunView()
    v.on_true_params(TrueParams(run="r", env="cliffwalking", params={"p": 0.0}, version=0, wall_time=0.0), 100.0)
    # episode 0 under v0: return 1 over 2 steps; the decision for step 0 arrives 5 ms after its state
    v.on_state(_state(0, 0), 100.0)
    v.on_decision(_decision(0, 0), 100.005)
    v.on_state(_state(0, 1), 100.01)
    v.on_decision(_decision(0, 1, met=False), 100.02)
    v.on_state(_state(0, 2, reward=1.0, done=True), 100.03)
    v.on_true_params(TrueParams(run="r", env="cliffwalking", params={"p": 0.2}, version=1, wall_time=0.0), 101.0)
    v.on_estimate(ParamEstimate(run="r", env="cliffwalking", params={"p": 0.19}, sigma={"p": 0.02},
                                source="noise-model", seq=7, wall_time=0.0), 101.1)
    v.on_alpha(AlphaSelected(run="r", alpha=0.25, scores={"0.0": 0.5, "0.25": 0.7}, stderr={"0.25": 0.1},
                             episodes={"0.0": 1, "0.25": 8}, sweep_ms=80.0, iterations_per_decision=5,
                             params_version=7), 101.3)
    # episode 1 starts under v0 and ends under v1; episode 2 is all v1 (late once); episode 3 never ends
    v.on_state(_state(1, 0), 101.5)
    v.on_state(_state(1, 1, reward=0.5, version=1, done=True), 101.6)
    for ep, r in ((2, 0.0), (4, 1.0)):
        v.on_state(_state(ep, 0, version=1), 102.0 + ep)
        v.on_state(_state(ep, 1, reward=r, version=1, done=True, late=True), 102.1 + ep)
    v.on_state(_state(3, 5, reward=9.0, version=1, done=True), 103.5)  # joined mid-episode: not counted
    # a status reply first, then the message itself: the message's arrival is what the table shows
    v.on_status(NodeStatus(run="r", node="simulator", params={"p": 0.3}, params_version=2), 108.0)
    # the estimate made from v2 arrives just before v2 itself (another path): it names v2, so it is v2's
    v.on_estimate(ParamEstimate(run="r", env="cliffwalking", params={"p": 0.31}, sigma={"p": 0.02},
                                source="noise-model", seq=9, true_version=2, wall_time=0.0), 108.49)
    v.on_true_params(TrueParams(run="r", env="cliffwalking", params={"p": 0.3}, version=2, wall_time=0.0), 108.5)
    snap = v.snapshot(now=110.0)
    assert snap["counts"] == {"states": 10, "decisions": 2, "over_budget": 1, "late": 2}
    assert snap["decisions"]["latency_ms"][0] == pytest.approx(5.0)
    assert snap["decisions"]["met"] == [True, False]
    ps = snap["per_second"]  # every full second from the first message to now (110), empty ones as zeros
    assert ps["t"] == list(range(100, 110)) and ps["decisions"] == [2] + [0] * 9
    assert ps["over_budget"] == [1] + [0] * 9 and ps["late"] == [0, 0, 0, 0, 1, 0, 1, 0, 0, 0]
    by = {r["group"]: r for r in snap["returns_by_version"]}
    assert set(by) == {"v0", "v0→v1", "v1"}
    assert by["v0"]["mean"] == 1.0 and by["v0"]["se"] is None
    assert by["v1"]["episodes"] == 2 and by["v1"]["mean"] == 0.5 and by["v1"]["se"] == pytest.approx(0.5)
    c0, c1, c2 = snap["changes"]
    assert c2["source"] == "wire" and c2["t"] == 108.5 and snap["nodes"]["simulator"]["status"]["params_version"] == 2
    assert c0["estimate"] is None and c1["estimate"]["seq"] == 7 and c2["estimate"]["seq"] == 9
    assert c1["estimate_delay_s"] == pytest.approx(0.1) and c1["sweep"]["alpha"] == 0.25
    assert c1["sweep_delay_s"] == pytest.approx(0.3) and c1["sweep"]["episodes"] == {"0.0": 1, "0.25": 8}
    assert snap["latest"]["g"] == [0.5, None, 0.7, 0.8] and snap["latest"]["action"] == 2


def test_feed_counts_malformed_messages_and_keeps_reading() -> None:
    topo = Topology()
    feed = None
    try:
        topo.session(listen=True)
        feed = Feed(topo.session(), "feed1", status_every_s=0.2)
        pub = topo.session()
        time.sleep(0.3)  # let the subscriptions reach the publisher
        pub.put(keys.decision("feed1"), b"\xc1 not msgpack")
        pub.put(keys.decision("feed1"), encode(_decision(0, 0).model_copy(update={"run": "feed1"})))
        pub.put(keys.decision("feed1"), encode(_decision(0, 0).model_copy(update={"run": "other"})))
        pub.put(keys.decision("feed1"), b"\x00" * (1 << 20))  # oversized: counted by its size, not kept
        assert wait_for(lambda: feed.snapshot()["received"].get("decision") == 4, 10)
        rejected = {"decision: decode": 1, "decision: wrong-run": 1, "decision: oversized": 1}
        assert wait_for(lambda: feed.snapshot()["rejected"] == rejected, 10), feed.snapshot()["rejected"]
        snap = feed.snapshot()
        assert snap["counts"]["decisions"] == 1 and snap["dropped"] == 0
        assert snap["nodes"]["agent"]["alive"] is False
    finally:
        if feed is not None:
            feed.close()
        topo.close()


def test_dashboard_bad_input_exits_2_naming_the_field(capsys) -> None:
    assert main(["dashboard", "--run", "x", "--port", "70000"]) == 2
    assert "--port" in capsys.readouterr().err
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert main(["dashboard", "--run", "x", "--port", str(s.getsockname()[1])]) == 2
    err = capsys.readouterr().err
    assert "--port" in err and "Traceback" not in err


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, b""


def test_the_demo_starts_a_dashboard_that_serves_the_page_and_its_vendored_scripts() -> None:
    topo = Topology()
    child = None
    try:
        topo.session(listen=True)
        child, url = start_dashboard("dash0", ["--connect", topo.ep], 0)
        status, page = _get(url)
        assert status == 200 and b"/static/uPlot.iife.min.js" in page and b"http" not in page.split(b"<body")[1]
        status, js = _get(url + "static/uPlot.iife.min.js")
        assert status == 200 and js.startswith(b"/*! https://github.com/leeoniya/uPlot")
        assert _get(url + "static/../dashboard.py")[0] == 404 and _get(url + "nothing")[0] == 404
        snap = json.loads(_get(url + "api/snapshot")[1])
        assert snap["run"] == "dash0" and snap["counts"] == {} and set(snap["nodes"]) == set(keys.NODES)
    finally:
        if child is not None:
            stop_children([child])
        topo.close()


def _chromium(url: str, *flags: str) -> str:
    with tempfile.TemporaryDirectory() as profile:
        out = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                              "--hide-scrollbars", "--no-first-run", f"--user-data-dir={profile}",
                              "--window-size=1400,1600", "--virtual-time-budget=4000", *flags, url],
                             capture_output=True, text=True, timeout=60)
    return out.stdout


def _start_dashboard(run: str, ep: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "agent.cli", "dashboard", "--run", run, "--connect", ep,
                             "--port", "0", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    line = proc.stdout.readline()
    m = re.search(r"(http://\S+)", line)
    assert m, f"no URL from the dashboard: {line!r} {proc.stderr.read() if proc.poll() is not None else ''}"
    return proc, m.group(1)


def _snapshot(url: str) -> dict:
    with urllib.request.urlopen(url + "api/snapshot", timeout=5) as r:
        return json.load(r)


@pytest.mark.skipif(CHROMIUM is None, reason=f"needs Chromium for the headless-browser test: {INSTALL}")
def test_the_page_fills_its_charts_while_a_lockstep_run_publishes(tmp_path) -> None:
    run = "dash1"
    topo = Topology()
    dash = None
    try:
        sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep")
        dash, url = _start_dashboard(run, topo.ep)
        det = DetectorNode("frozenlake", run, topo.session(), sigma={"p": 0.02})
        # α < 1 on the whole grid, so every decision searches and the page shows Ḡ; scored by episodes, whose
        # counts per α the page shows (the tabular preset's exact score plays none)
        agent = AgentDaemon("frozenlake", run, topo.session(), budget_ms=5,
                            sweep={**SMALL_SWEEP, "grid": (0.0, 0.25, 0.5), "score": "episodes"}, alpha="auto")
        for n in (sim, det, agent):
            topo.start(n)
        assert wait_for(lambda: _snapshot(url)["counts"].get("decisions", 0) >= 20, 30), "no decisions reach it"
        topo.sessions[-1].put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.8"},
                                                                    seq=1)))

        def filled() -> bool:
            s = _snapshot(url)
            return (len(s["changes"]) >= 2 and s["changes"][-1]["sweep"] is not None and len(s["episodes"]) >= 3
                    and all(n["alive"] for n in s["nodes"].values()) and len(s["per_second"]["t"]) >= 2)
        assert wait_for(filled, 40), f"the feed never filled: {json.dumps(_snapshot(url))[:2000]}"
        sweep = _snapshot(url)["changes"][-1]["sweep"]  # the daemon sends each α's episodes with its score
        assert set(sweep["episodes"]) == set(sweep["scores"]) and all(n >= 1 for n in sweep["episodes"].values())
        dom = _chromium(url, "--dump-dom")
        polls = re.search(r'<body[^>]*data-polls="(\d+)"', dom)
        assert polls and int(polls.group(1)) >= 1, dom[:2000]
        for chart in CHARTS:
            m = re.search(rf'id="{chart}"[^>]*data-points="(\d+)"', dom)
            assert m and int(m.group(1)) > 0, f"chart {chart} is empty"
        assert re.search(r'id="changes"[^>]*data-rows="([2-9]|\d\d+)"', dom), "no params changes listed"
        assert dom.count("node up") == 3, "not every node is shown alive"
        # the docs' screenshot is redrawn only when asked for: a test run leaves the tracked files as they are
        shot = ROOT / "results" / "dashboard.png" if os.environ.get("PAMCTS_REDRAW_SCREENSHOT") else tmp_path / "d.png"
        _chromium(url, f"--screenshot={shot}")
        assert shot.stat().st_size > 10_000 and time.time() - shot.stat().st_mtime < 60
    finally:
        if dash is not None:
            dash.terminate()
            dash.wait(10)
        topo.close()
