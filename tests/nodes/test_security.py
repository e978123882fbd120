"""The secured wire of ``pamcts certs`` with a real TLS router (``pamcts router --zenoh-config``): who may
join, and every key × role combination of puts, query answers and liveliness tokens."""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import pytest

from agent.errors import StartupError
from agent.nodes.harness import free_port, spawn_cli, stop_children, wait_for_port
from agent.nodes.runtime import open_session, zenoh_config
from agent.nodes.security import ROLES, write_certs
from schemas import keys
from tests.node_helpers import cli_run

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes

WRITERS = ("simulator", "detector", "agent", "operator", "viewer")
#: Every key a node puts, and who may put it (written out here, not read from the ACL under test).
PUTS = {"state": {"simulator"}, "true_params": {"simulator"}, "estimate": {"detector"},
        "decision": {"agent"}, "alpha": {"agent"}, "change": {"operator"}}
ANSWERS = {keys.true_params: {"simulator"}, keys.estimate: {"detector"},
           (lambda run: keys.status(run, "simulator")): {"simulator"},
           (lambda run: keys.status(run, "detector")): {"detector"},
           (lambda run: keys.status(run, "agent")): {"agent"}}
TOKENS = {"simulator": {"simulator"}, "detector": {"detector"}, "agent": {"agent"}}


@pytest.fixture(scope="module")
def wire(tmp_path_factory: pytest.TempPathFactory):
    """A CA and the roles' configs in a folder, and a router listening on TLS only with their ACL."""
    folder = tmp_path_factory.mktemp("certs")
    port = free_port()
    write_certs(folder, ["localhost", "127.0.0.1"], router=f"tls/localhost:{port}", listen=f"tls/127.0.0.1:{port}")
    router = spawn_cli(["router", "--zenoh-config", str(folder / "router.json5")])
    try:
        wait_for_port(f"tcp/127.0.0.1:{port}", 60)
        yield folder, port
    finally:
        stop_children([router])


def _eventually(get, expected: set, timeout_s: float = 5.0) -> bool:
    """Whether ``get()`` returns ``expected`` within ``timeout_s`` (asked again while it does not)."""
    end = time.monotonic() + timeout_s
    while True:
        if get() == expected:
            return True
        if time.monotonic() > end:
            return False
        time.sleep(0.2)


def _session(folder: Path, role: str):
    return open_session(zenoh_config(None, None, None, str(folder / f"{role}.json5")))


def test_certs_writes_a_ca_and_for_every_role_a_certificate_a_private_key_and_a_config(tmp_path: Path) -> None:
    out = cli_run("certs", "--out", str(tmp_path / "c"), "--host", "plant.local")
    assert out.returncode == 0, out.stderr
    for role in ROLES:
        assert (tmp_path / "c" / f"{role}.pem").read_bytes().startswith(b"-----BEGIN CERTIFICATE")
        assert (tmp_path / "c" / f"{role}-key.pem").stat().st_mode & 0o077 == 0  # the owner's only
        cfg = json.loads((tmp_path / "c" / f"{role}.json5").read_text())
        assert cfg["transport"]["link"]["protocols"] == ["tls"]
        assert cfg["mode"] == ("router" if role == "router" else "client")
    again = cli_run("certs", "--out", str(tmp_path / "c"))
    assert again.returncode == 2 and "already holds a CA" in again.stderr  # nothing overwritten
    assert cli_run("certs", "--out", str(tmp_path / "c"), "--keep").returncode == 0
    bad = cli_run("certs", "--out", str(tmp_path / "d"), "--router", "tcp/localhost:7447")
    assert bad.returncode == 2 and "--router" in bad.stderr and "tls/" in bad.stderr


def test_a_plain_tcp_client_or_a_certificate_of_another_ca_cannot_join(wire, tmp_path: Path) -> None:
    folder, port = wire
    with pytest.raises(StartupError):
        open_session(zenoh_config("client", [f"tcp/127.0.0.1:{port}"], None, None, env={}))
    other = tmp_path / "other"
    write_certs(other, ["localhost"], router=f"tls/localhost:{port}")
    with pytest.raises(StartupError):
        _session(other, "operator")
    viewer = _session(folder, "viewer")  # the wire's own certificates do join
    viewer.close()


def test_only_each_keys_role_may_put_on_it(wire) -> None:
    folder, _ = wire
    listeners = [_session(folder, "viewer"), _session(folder, "agent")]
    got: list[set[str]] = [set(), set()]
    for s, into in zip(listeners, got, strict=True):
        s.declare_subscriber("pamcts/**", lambda sample, into=into: into.add(str(sample.key_expr)))
    writers = {role: _session(folder, role) for role in WRITERS}
    try:
        expected = {getattr(keys, name)(f"acl-{role}") for name, who in PUTS.items() for role in who}
        end = time.monotonic() + 10
        while any(g != expected for g in got) and time.monotonic() < end:
            # again until the allowed ones arrive: a put before the router knows the listeners is lost
            for role, s in writers.items():
                for name in PUTS:
                    s.put(getattr(keys, name)(f"acl-{role}"), role.encode())
            time.sleep(0.3)
        time.sleep(0.3)  # a denied put arriving late would show here
        assert got[0] == expected and got[1] == expected  # the viewer and the agent see the same, allowed puts
    finally:
        for s in (*listeners, *writers.values()):
            s.close()


def test_only_each_keys_role_may_answer_queries_and_hold_tokens_on_it(wire) -> None:
    import zenoh

    folder, _ = wire
    viewer = _session(folder, "viewer")
    writers = {role: _session(folder, role) for role in WRITERS}
    held = []  # a token is undeclared when dropped
    try:
        for role, s in writers.items():
            run = f"acl-{role}"
            for key in ANSWERS:
                s.declare_queryable(key(run), lambda q, role=role: q.reply(q.key_expr, role.encode()))
            for node in (*TOKENS, "operator", "viewer"):
                held.append(s.liveliness().declare_token(keys.alive(run, node)))

        def answered(key: str) -> set[str]:
            replies = viewer.get(key, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
                                 timeout=1.0)
            return {r.ok.payload.to_bytes().decode() for r in replies if r.ok is not None}

        def tokens(run: str) -> set[str]:
            return {str(r.ok.key_expr).rsplit("/", 1)[1]
                    for r in viewer.liveliness().get(keys.alive(run, "*"), timeout=1.0) if r.ok is not None}

        answers = {key(f"acl-{role}"): {role} & who for role in WRITERS for key, who in ANSWERS.items()}
        held_by = {f"acl-{role}": {node for node, who in TOKENS.items() if role in who} for role in WRITERS}
        for key, want in answers.items():  # asked again until the allowed declarations have reached the router
            assert not want or _eventually(functools.partial(answered, key), want), key
        for run, want in held_by.items():
            assert not want or _eventually(functools.partial(tokens, run), want), run
        for key, want in answers.items():  # then every role x key once more: exactly the allowed ones
            assert answered(key) == want, key
        for run, want in held_by.items():
            assert tokens(run) == want, run
    finally:
        for s in (viewer, *writers.values()):
            s.close()


@pytest.mark.slow
def test_a_viewers_inject_is_not_applied_and_the_operators_is(wire) -> None:
    folder, _ = wire
    run = "acl-inject"
    sim = spawn_cli(["simulator", "--run", run, "--env", "frozenlake", "--wait-for-agent", "0",
                     "--zenoh-config", str(folder / "simulator.json5")])
    try:
        viewer = _session(folder, "viewer")
        try:
            end = time.monotonic() + 60
            while not list(viewer.liveliness().get(keys.alive(run, "simulator"), timeout=1.0)):
                assert time.monotonic() < end and sim.poll() is None, "the simulator did not start"
                time.sleep(0.2)
        finally:
            viewer.close()
        as_viewer = cli_run("inject", "--run", run, "--env", "frozenlake", "--set", "p=19/30",
                            "--zenoh-config", str(folder / "viewer.json5"))
        assert as_viewer.returncode == 2 and "not applied" in as_viewer.stderr, as_viewer.stderr
        as_operator = cli_run("inject", "--run", run, "--env", "frozenlake", "--set", "p=19/30",
                              "--zenoh-config", str(folder / "operator.json5"))
        assert as_operator.returncode == 0, as_operator.stderr
        out = json.loads(as_operator.stdout)
        assert out["applied"] and out["params_version"] == 1  # the viewer's change never reached it
    finally:
        stop_children([sim])
