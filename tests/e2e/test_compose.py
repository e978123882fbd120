"""docker-compose.yml as the image runs it, without Docker (no Docker engine on our machines).

The image is reproduced: the files the Dockerfile copies are built into a wheel, the wheel is installed
non-editable into a fresh virtual environment (its dependencies reused from the project's venv through a
``.pth`` line, so nothing is downloaded), and every service of the compose file runs from a directory
outside the repository with exactly its command, its environment and the image's entrypoint; only the
router's host name and port become ``127.0.0.1`` and a free port. Each service starts once the
services it depends on pass their compose healthchecks (run as written, from the installed package).
Then a change is injected from the host and watched as with ``docker compose run``: decisions flow,
the change is applied and a new α is selected for it.
"""

from __future__ import annotations

import ast
import json
import os
import queue
import re
import shlex
import shutil
import signal
import subprocess
import sys
import sysconfig
import threading
import time
import tomllib
from pathlib import Path

import pytest
import yaml

from agent.nodes.harness import free_port, stop_children

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = {k: v for k, v in COMPOSE["services"].items() if not v.get("profiles")}  # what `up` starts
NODE_SERVICES = {k: v for k, v in SERVICES.items() if k != "certs"}  # the long-running ones, with healthchecks
ROUTER_EP = re.compile(r"(tcp|tls)/(router|0\.0\.0\.0|127\.0\.0\.1):7447")
#: container path -> the file this test puts there (the compose file's volumes, router endpoint rewritten)
MOUNTS: dict[str, str] = {}


def _config(svc: dict) -> dict:
    """The run config a service reads: the file its volumes mount at its PAMCTS_CONFIG path."""
    where = (svc.get("environment") or {}).get("PAMCTS_CONFIG")
    host = next(v.split(":")[0] for v in svc.get("volumes", []) if v.split(":")[1] == where)
    return tomllib.loads((ROOT / host).read_text())


def _mount(svc: dict, tmp: Path, port: int) -> None:
    """A service's volumes under ``tmp``: a named volume (the compose file's ``volumes``) a directory, a file its
    copy with the router's endpoint and the named volumes' container paths rewritten."""
    volumes = [v.split(":")[:2] for v in svc.get("volumes", [])]
    named = {container: tmp / "volumes" / host for host, container in volumes if host in COMPOSE.get("volumes", {})}
    for container, target in named.items():
        target.mkdir(parents=True, exist_ok=True)
        MOUNTS[container] = str(target)
    for host, container in volumes:
        if container in named:
            continue
        target = tmp / "mounts" / container.lstrip("/")
        target.parent.mkdir(parents=True, exist_ok=True)
        text = _endpoints((ROOT / host).read_text(), port)
        for path, where in named.items():
            text = text.replace(f'"{path}"', json.dumps(str(where)))
        target.write_text(text)
        MOUNTS[container] = str(target)


def _endpoints(text: str, port: int) -> str:
    """The router's endpoints of the compose file in ``text`` made ``127.0.0.1`` and the test's port."""
    return ROUTER_EP.sub(lambda m: f"{m.group(1)}/127.0.0.1:{port}", text)


def _host_path(value: str) -> str:
    """A container path under a mount (a file, or a named volume's folder) made the test's path for it."""
    for container, target in MOUNTS.items():
        if value == container or value.startswith(container + "/"):
            return target + value[len(container):]
    return value


def _dockerfile() -> tuple[list[tuple[list[str], str]], list[str]]:
    """The Dockerfile's ``COPY`` lines (sources, destination) and its ``ENTRYPOINT``."""
    copies, entry = [], []
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            *srcs, dest = shlex.split(line)[1:]
            copies.append((srcs, dest))
        elif line.startswith("ENTRYPOINT "):
            entry = json.loads(line.split(None, 1)[1])
    return copies, entry


def test_compose_file_is_coherent() -> None:
    assert set(SERVICES) == {"certs", "router", "simulator", "detector", "agent"}
    images = {svc["image"] for svc in SERVICES.values()}
    assert len(images) == 1, images  # one image for all
    assert SERVICES["certs"]["restart"] == "no" and "--keep" in SERVICES["certs"]["command"]  # once, then kept
    runs = set()
    for name, svc in NODE_SERVICES.items():
        assert svc["init"] is True and svc["restart"] == "on-failure"
        test = svc["healthcheck"]["test"]
        assert test[:3] == ["CMD", "pamcts", "health"] and test[test.index("--node") + 1] == name
        assert "pamcts-certs:/etc/pamcts/certs:ro" in svc["volumes"]
        for dep, cond in svc.get("depends_on", {}).items():
            want = "service_completed_successfully" if dep == "certs" else "service_healthy"
            assert cond == {"condition": want} and dep in SERVICES
        if name != "router":
            assert svc["command"] == [name]  # everything else comes from the run's config file
            assert svc["environment"]["ZENOH_CONFIG"] == f"/etc/pamcts/certs/{name}.json5"  # its own identity
            cfg = _config(svc)
            runs.add((cfg["run"], cfg["env"]))
            assert cfg["zenoh"] == {"mode": "client", "connect": ["tls/router:7447"]}
            assert test[test.index("--run") + 1] == cfg["run"]
    assert len(runs) == 1  # all three nodes on one run and one environment
    cfg = _config(SERVICES["simulator"])  # the simulator and the agent keep their state on the named volume
    for name in ("simulator", "agent"):
        assert f"pamcts-state:{cfg['state_dir']}" in SERVICES[name]["volumes"]
    _, entry = _dockerfile()
    assert entry == ["pamcts"]
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".venv", ".git", "results"} <= set(ignored)


def _order() -> list[str]:
    """Services in an order that starts each after what it depends on."""
    done: list[str] = []
    while len(done) < len(SERVICES):
        for name, svc in SERVICES.items():
            if name not in done and all(d in done for d in svc.get("depends_on", {})):
                done.append(name)
    return done


def _install_image(tmp: Path) -> Path:
    """Build the wheel from the Dockerfile's COPY sources; install it into a fresh venv; return its bin/."""
    src = tmp / "src"
    src.mkdir()
    copies, _ = _dockerfile()
    for srcs, _dest in copies:
        for s in srcs:
            p = ROOT / s
            if p.is_dir():
                shutil.copytree(p, src / s, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            else:
                shutil.copy2(p, src / s)
    wheels = tmp / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                    str(wheels), str(src)], check=True, capture_output=True, timeout=120)
    (wheel,) = wheels.glob("pamcts-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=60)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # the dependencies (torch, zenoh, …) from the project's venv, after the venv's own site-packages;
    # a plain path line, so the project's editable-install hook there is not run
    (site / "_pamcts_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed",
                    "--no-warn-script-location", str(wheel)], check=True, capture_output=True, timeout=120)
    return venv / "bin"


def _env(extra: dict[str, str], port: int) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ZENOH_", "PYTHON", "PAMCTS_"))}
    env.update({k: _host_path(_endpoints(str(v), port)) for k, v in extra.items()})
    return env


def _args(args: list[str], port: int) -> list[str]:
    return [_host_path(_endpoints(str(a), port)) for a in args]


def _healthy(bin_: Path, svc: dict, port: int, cwd: Path, timeout_s: float) -> tuple[bool, str]:
    test = svc["healthcheck"]["test"]
    assert test[0] == "CMD"
    cmd = [str(bin_ / test[1]), *_args(test[2:], port)]
    end, out = time.monotonic() + timeout_s, ""
    while time.monotonic() < end:
        p = subprocess.run(cmd, env=_env(svc.get("environment") or {}, port), cwd=cwd, capture_output=True,
                           text=True, timeout=60)
        out = p.stdout + p.stderr
        if p.returncode == 0:
            return True, out
        time.sleep(0.5)
    return False, out


def _reader(proc: subprocess.Popen, lines: queue.Queue) -> None:
    for line in proc.stdout:
        lines.put(line.rstrip("\n"))


def _own_processes(marker: str) -> list[str]:
    left = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if marker in cmd:
                left.append(f"{d.name}: {cmd}")
    return left


@pytest.mark.slow
def test_compose_services_start_from_the_installed_wheel_and_reselect_alpha(tmp_path: Path) -> None:
    bin_ = _install_image(tmp_path)
    work = tmp_path / "work"  # the container's working directory: not the repository
    work.mkdir()
    probe = subprocess.run(
        [str(bin_ / "python"), "-c", "import agent, json; from agent.policies.checkpoints import CHECKPOINT_DIR, "
         "default_checkpoint; print(json.dumps([agent.__file__, str(CHECKPOINT_DIR), "
         "default_checkpoint('frozenlake').is_file()]))"],
        cwd=work, env=_env({}, 0), capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    pkg, ckpt_dir, shipped = json.loads(probe.stdout)
    venv = str(tmp_path / "venv")
    assert pkg.startswith(venv) and ckpt_dir.startswith(venv) and shipped, (pkg, ckpt_dir)
    assert not pkg.startswith(str(ROOT))

    port = free_port()
    for svc in SERVICES.values():
        _mount(svc, tmp_path, port)
    _, entry = _dockerfile()
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    watch = None
    try:
        for name in _order():
            svc = SERVICES[name]
            for dep, cond in svc.get("depends_on", {}).items():
                if cond["condition"] == "service_completed_successfully":  # the certs, written once
                    assert procs[dep].wait(timeout=60) == 0, logs[dep].read_text()[-1500:]
                    continue
                ok, out = _healthy(bin_, SERVICES[dep], port, work, 90)
                assert ok, f"{dep} not healthy: {out[-1500:]}\n{logs[dep].read_text()[-1500:]}"
            logs[name] = tmp_path / f"{name}.log"
            procs[name] = subprocess.Popen(
                [str(bin_ / entry[0]), *entry[1:], *_args(svc["command"], port)],
                env=_env(svc.get("environment") or {}, port), cwd=work, start_new_session=True,
                stdout=logs[name].open("w"), stderr=subprocess.STDOUT)
        for name, svc in NODE_SERVICES.items():
            ok, out = _healthy(bin_, svc, port, work, 90)
            assert ok, f"{name} not healthy: {out[-1500:]}\n{logs[name].read_text()[-1500:]}"
        health = json.loads(out.strip().splitlines()[-1])
        assert health["healthy"] and health["alive"] and health["status"]["node"] == "agent"

        agent = SERVICES["agent"]
        run, env_name = _config(agent)["run"], _config(agent)["env"]
        # `docker compose run --rm --no-deps agent watch --run compose --every 2`: the agent service's
        # environment, the image's entrypoint
        watch = subprocess.Popen([str(bin_ / entry[0]), "watch", "--run", run, "--every", "2", "--seconds", "90"],
                                 env=_env(agent["environment"], port), cwd=work, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, start_new_session=True)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=_reader, args=(watch, lines), daemon=True).start()
        seen: list[str] = []

        def wait_for(pred, timeout_s: float) -> str | None:
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                try:
                    line = lines.get(timeout=0.2)
                except queue.Empty:
                    continue
                seen.append(line)
                if pred(line):
                    return line
            return None

        decision = re.compile(r"^\s*\d+\s+\d+\s+\d+\s+[\d.]+\s+\d+\s+[\d.]+\s+(yes|NO)\s+v(\d+)")
        line = wait_for(decision.match, 60)
        assert line, "no decisions watched:\n" + "\n".join(seen[-20:])
        before = int(decision.match(line).group(2))  # the agent's params version (the simulator's)

        # from the host: the router's published port, the operator's identity (a copy of the certs volume)
        operator = _host_path("/etc/pamcts/certs/operator.json5")
        inj = subprocess.run([str(bin_ / "pamcts"), "inject", "--run", run, "--env", env_name, "--set", "p=19/30",
                              "--zenoh-config", operator, "--connect", f"tls/127.0.0.1:{port}"],
                             env=_env({}, port), cwd=work, capture_output=True, text=True, timeout=60)
        assert inj.returncode == 0, inj.stdout + inj.stderr
        res = json.loads(inj.stdout.strip().splitlines()[-1])
        assert res["applied"] is True and abs(res["params"]["slip"][0] - 19 / 30) < 1e-9, res

        alpha = re.compile(r"^\* α = ([\d.]+) for v(\d+) ")
        got = wait_for(lambda s: bool((m := alpha.match(s)) and int(m.group(2)) > before), 60)
        assert got, f"no α selected after the change (agent version {before}):\n" + "\n".join(seen[-30:])
        version = int(alpha.match(got).group(2))
        estimate = next((s for s in seen if s.startswith("* estimate #") and f"for true params v{version})" in s),
                        None)  # the estimate the α was swept for names the same, the simulator's, version
        assert estimate, "\n".join(seen[-30:])
        assert abs(ast.literal_eval(estimate.split(": ", 1)[1])["slip"][0] - 19 / 30) < 0.15, estimate
        assert 0.0 <= float(alpha.match(got).group(1)) <= 1.0
        # decisions go on, on the new model
        assert wait_for(lambda s: bool((m := decision.match(s)) and int(m.group(2)) == version), 20), \
            "\n".join(seen[-20:])
        for name, p in procs.items():
            alive = name not in NODE_SERVICES or p.poll() is None
            assert alive, f"{name} exited {p.returncode}: {logs[name].read_text()[-1500:]}"
    finally:
        children = ([watch] if watch else []) + list(procs.values())[::-1]
        stop_children(children, timeout_s=10)
        for p in children:  # what a node spawned (the agent's sweep worker), as `init: true` would reap it
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 5
    while _own_processes(str(tmp_path)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _own_processes(str(tmp_path)), "orphan processes"
    assert all(p.returncode == 0 for p in procs.values()), {k: p.returncode for k, p in procs.items()}
