"""`pamcts status`, lifecycle logs, the `--config run.toml` file, and the JSON Schemas for outside subscribers.

Status tests run real nodes over real Zenoh sessions on 127.0.0.1 (free ports, multicast off).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import msgpack
import pytest

from agent.cli import build_parser
from agent.cli.config import parse_args
from agent.cli.schema import registry_schemas
from agent.nodes.harness import free_port, spawn_cli, stop_children, wait_for_port
from schemas import KEY_EXPRS, MESSAGES, write_json_schemas
from schemas.messages import (
    AlphaSelected,
    ChangeCommand,
    Decision,
    NodeStatus,
    ParamEstimate,
    State,
    TrueParams,
)
from schemas.wire import encode

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
ENV.pop("PAMCTS_CONFIG", None)


def pamcts(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=ENV)


def spawn(*args: str) -> subprocess.Popen:
    return spawn_cli(list(args), env=ENV)


# -- schemas ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("schemas")
    paths = write_json_schemas(str(out), **registry_schemas())
    return {Path(p).name.removesuffix(".schema.json"): json.loads(Path(p).read_text()) for p in paths}


def _wire(msg) -> dict:
    """What an outside subscriber sees: the msgpack payload, unpacked."""
    return msgpack.unpackb(encode(msg), raw=False)


LAKE = {"map": ["SFFF", "FHFH", "FFFH", "HFFG"], "slip": [0.8, 0.1, 0.1]}
REAL = [
    State(run="r", episode=1, step=2, env="frozenlake", observation=[3.0], action=1, reward=0.0, terminated=False,
          truncated=False, wall_time=1.0),
    TrueParams(run="r", env="frozenlake", params=LAKE, version=3, wall_time=1.0),
    TrueParams(run="r", env="cliffwalking", params={"p": 0.1, "rows": 5, "cols": 6}, version=0, wall_time=1.0),
    ParamEstimate(run="r", env="cartpole", params={"gravity": 50.0, "masscart": 1.0, "masspole": 0.1,
                                                   "length": 0.5, "force_mag": 10.0, "tau": 0.02},
                  sigma={"gravity": 1.0}, source="noise-model", seq=7, wall_time=1.0),
    Decision(run="r", episode=0, step=0, action=1, alpha=0.5, q_values=[0.1, 0.2], g_values=[None, 1.0],
             iterations=10, decision_ms=3.0, deadline_met=True, params_version=0),
    ChangeCommand(run="r", env="frozenlake", set={"p": "19/30"}, seq=5),
    AlphaSelected(run="r", alpha=0.3, scores={"0.3": 0.9}, sweep_ms=12.0, iterations_per_decision=25,
                  params_version=5),
    NodeStatus(run="r", node="simulator", params=LAKE, params_version=1),
    NodeStatus(run="r", node="agent"),
]


def test_schemas_state_fields_encoding_and_keys(written) -> None:
    for kind in MESSAGES:
        s = written[kind]
        assert s["x-pamcts-encoding"] == "application/msgpack" and s["x-pamcts-key"] == KEY_EXPRS[kind]
        assert "msgpack" in s["$comment"] and KEY_EXPRS[kind] in s["$comment"]
        assert s["properties"]["run"]["description"] and s["properties"]["schema_version"]["description"]
    assert written["state"]["x-pamcts-key"] == "pamcts/{run}/sim/state"
    assert written["node_status"]["x-pamcts-key"] == "pamcts/{run}/{node}/status"
    assert written["params.frozenlake"]["properties"]["slip"]["maxItems"] == 3
    assert set(written["true_params"]["properties"]["env"]["enum"]) >= {"cartpole", "frozenlake", "cliffwalking"}


@pytest.mark.parametrize("msg", REAL, ids=lambda m: m.kind)
def test_real_encoded_messages_validate_against_the_written_schemas(written, msg) -> None:
    jsonschema.validate(_wire(msg), written[msg.kind])


@pytest.mark.parametrize(("kind", "change"), [
    ("true_params", {"params": {"map": LAKE["map"], "slip": [0.5, 0.5]}}),  # slip needs 3 values
    ("true_params", {"params": {"map": LAKE["map"], "slip": LAKE["slip"], "gravity": 1.0}}),  # not a lake key
    ("true_params", {"env": "cartpole"}),  # a lake's params are not CartPole's
    ("param_estimate", {"params": {"gravity": "heavy", "masscart": 1.0, "masspole": 0.1, "length": 0.5,
                                   "force_mag": 10.0, "tau": 0.02}}),
    ("node_status", {"params": {"wind": 3}}),
    ("change", {"set": {"map": "8x8"}}),  # fixed for a run: a change may not set it
    ("true_params", {"env": "pong"}),
])
def test_a_bad_params_value_fails_the_schema(written, kind, change) -> None:
    msg = next(m for m in REAL if m.kind == kind)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**_wire(msg), **change}, written[kind])


def test_pamcts_schema_writes_the_per_environment_params(tmp_path) -> None:
    p = pamcts("schema", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "params.frozenlake.schema.json").exists() and (tmp_path / "decision.schema.json").exists()
    s = json.loads((tmp_path / "true_params.schema.json").read_text())
    assert "params.frozenlake" in s["$defs"] and s["allOf"]


# -- config ------------------------------------------------------------------------------------------
def _toml(tmp_path: Path, text: str) -> str:
    p = tmp_path / "run.toml"
    p.write_text(text)
    return str(p)


def test_config_gives_defaults_and_flags_override(tmp_path) -> None:
    cfg = _toml(tmp_path, 'run = "lake"\nenv = "frozenlake"\nset = { map = "4x4", slip = [0.8, 0.1, 0.1] }\n'
                          'budget_ms = 15\nperiod_ms = 40\nlog = "warning"\n'
                          '[zenoh]\nconnect = "tcp/127.0.0.1:9"\n[sweep]\nenabled = false\nscore = "tables"\n'
                          '[simulator]\nmode = "lockstep"\n[detector]\nsigma = { p = 0.05 }\n')
    a = parse_args(build_parser(), ["agent", "--config", cfg])
    assert (a.run, a.env, a.budget_ms, a.period_ms, a.no_sweep, a.sweep_score) == ("lake", "frozenlake", 15.0, 40.0,
                                                                                   True, "tables")
    assert a.set == ["map=4x4", "slip=0.8,0.1,0.1"] and a.connect == ["tcp/127.0.0.1:9"] and a.quiet
    a = parse_args(build_parser(), ["agent", "--config", cfg, "--run", "other", "--budget-ms", "5",
                                    "--set", "slip=1,0,0", "--connect", "tcp/127.0.0.1:10"])
    assert (a.run, a.budget_ms, a.connect) == ("other", 5.0, ["tcp/127.0.0.1:10"])
    assert a.set[-1] == "slip=1,0,0"  # flags come after the file's: they win
    s = parse_args(build_parser(), ["simulator", f"--config={cfg}"])
    assert (s.sim_mode, s.agent_budget_ms, s.period_ms) == ("lockstep", 15.0, 40.0)
    d = parse_args(build_parser(), ["detector", "--config", cfg])
    assert d.sigma == ["p=0.05"]
    os.environ["PAMCTS_CONFIG"] = cfg
    try:
        st = parse_args(build_parser(), ["status"])
    finally:
        del os.environ["PAMCTS_CONFIG"]
    assert st.run == "lake"
    de = parse_args(build_parser(), ["demo", "--config", cfg])
    assert (de.run, de.env, de.budget_ms, de.period_ms) == ("lake", "frozenlake", 15.0, 40.0)


def test_the_example_config_is_valid_for_every_command() -> None:
    example = str(Path(__file__).parents[2] / "examples" / "run.toml")
    for cmd in ("simulator", "detector", "agent", "status", "watch", "demo"):
        a = parse_args(build_parser(), [cmd, "--config", example])
        assert a.run == "lake"


@pytest.mark.parametrize(("text", "needles"), [
    ('run = "x"\nbudget = 20\n', ["'budget'", "budget_ms"]),
    ('run = "x"\n[agent]\nalpah = 0.5\n', ["'agent.alpah'", "alpha"]),
    ('run = "x"\n[zenoh]\nmode = "router"\n', ["zenoh.mode", "'router'", "peer, client"]),
    ('run = "x"\nenv = "pong"\n', ["env", "'pong'", "frozenlake"]),
    ('run = "x"\nbudget_ms = "fast"\n', ["budget_ms", "'fast'", "a number"]),
    ('run = "x"\n[sweep]\nenabled = "yes"\n', ["sweep.enabled", "true or false"]),
    ('run = "x"\n[detector]\nsigma = { p = -1 }\n', ["detector.sigma.p", "-1"]),
    ('run = "x"\nzenoh = 3\n', ["zenoh", "table"]),
    ('run = \n', ["not valid TOML"]),
])
@pytest.mark.slow
def test_a_bad_config_exits_2_naming_key_value_and_what_is_accepted(tmp_path, text, needles) -> None:
    p = pamcts("agent", "--config", _toml(tmp_path, text), timeout=60)
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line and "run.toml" in line
    for n in needles:
        assert n in line, line


# -- status and logs over real Zenoh -----------------------------------------------------------------
def _wait_alive(cfg: str, node: str, procs: list[subprocess.Popen], timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for c in procs:
            assert c.poll() is None, c.stderr.read()
        r = pamcts("status", "--config", cfg, "--json", "--timeout", "0.5", timeout=60)
        if json.loads(r.stdout)["nodes"][node]["alive"]:
            return
        time.sleep(0.3)
    raise AssertionError(f"{node} never came up")


@pytest.mark.slow
def test_status_shows_every_node_and_names_the_missing_one(tmp_path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    run = f"st{os.getpid()}"
    cfg = _toml(tmp_path, f'run = "{run}"\nenv = "frozenlake"\nperiod_ms = 50\nbudget_ms = 10\n'
                          f'[zenoh]\nconnect = "{ep}"\n[sweep]\nenabled = false\n')
    procs: list[subprocess.Popen] = []
    try:
        sim = spawn("simulator", "--config", cfg, "--connect", "tcp/127.0.0.1:9", "--listen", ep)  # flags win
        procs.append(sim)
        wait_for_port(ep)
        det = spawn("detector", "--config", cfg, "-q")
        agent = spawn("agent", "--config", cfg)
        procs += [det, agent]
        for n in ("simulator", "detector", "agent"):
            _wait_alive(cfg, n, procs)
        r = pamcts("status", "--config", cfg, "--json", timeout=60)
        assert r.returncode == 0, r.stderr
        rep = json.loads(r.stdout)
        assert rep["ok"] and rep["missing"] == [] and rep["run"] == run
        for n in ("simulator", "detector", "agent"):
            assert rep["nodes"][n]["alive"] and rep["nodes"][n]["status"]["node"] == n
        assert rep["nodes"]["agent"]["status"]["alpha"] is not None
        watch = pamcts("watch", "--run", run, "--connect", ep, "--seconds", "2", timeout=60)
        assert watch.returncode == 0 and "decisions; decision ms p50 " in watch.stdout, watch.stdout[-500:]
        agent_st = json.loads(pamcts("status", "--config", cfg, "--json", timeout=60).stdout)["nodes"]["agent"]
        assert 0 < agent_st["status"]["decision_ms_p50"] <= agent_st["status"]["decision_ms_p99"]
        table = pamcts("status", "--run", run, "--connect", ep, timeout=60)
        assert table.returncode == 0 and "simulator" in table.stdout and "agent" in table.stdout
        assert "decision ms p50" in table.stdout
        stop_children([agent])
        r = pamcts("status", "--config", cfg, "--timeout", "1", timeout=60)
        assert r.returncode == 1
        assert "agent" in r.stderr and "missing: agent" in r.stdout
        rep = json.loads(pamcts("status", "--config", cfg, "--json", "--timeout", "1", timeout=60).stdout)
        assert rep["missing"] == ["agent"] and rep["nodes"]["simulator"]["alive"]
    finally:
        stop_children(procs)
    sim_log = sim.stderr.read()
    agent_log = agent.stderr.read()
    det_log = det.stderr.read()
    assert "INFO simulator: starting" in sim_log and "INFO simulator: ready" in sim_log, sim_log
    assert "INFO agent: ready" in agent_log, agent_log
    assert "INFO" not in det_log, det_log  # -q: warnings only


@pytest.mark.parametrize(("args", "needle"), [
    (("--run", "a*"), "run"),
    (("--run", "x", "--timeout", "0"), "timeout"),
    (("--run", "x", "--timeout", "-1"), "timeout"),
])
def test_status_bad_input_exits_2(args, needle) -> None:
    p = pamcts("status", *args, timeout=60)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr
