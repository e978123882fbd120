"""docker-compose.yml with Docker's engine: build, up, health, inject, a new α, a killed node back with the
change kept, down.

Docker's engine and Compose come from apt where they are missing (as root; otherwise the test skips), and the
engine is started where none runs. Where ``python:3.11-slim`` cannot be pulled (no Docker Hub), the base image
is built from Debian's packages (debootstrap, ``deploy/python-base.Dockerfile``, trusting what this machine
trusts) and the test says so. torch comes from what this machine's pip resolves for ``torch==2.13.0`` where
that is a CPU build (served to the build over HTTP, ``TORCH_FIND_LINKS``), else from the Dockerfile's CPU index.
The compose project has a name of its own and is taken down with its volumes at the end. With
``PAMCTS_ENGINE_OUT=FILE`` the timings it measured (first start, kill → deciding again) are written there.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

pytestmark = pytest.mark.engine

ROOT = Path(__file__).resolve().parents[2]
PROJECT = "pamcts-engine-test"
BASE = "python:3.11-slim"
MIRROR = "http://deb.debian.org/debian"
CA_BUNDLE = "/etc/ssl/certs/ca-certificates.crt"  # Debian's trust store (update-ca-certificates)


def _sh(*cmd: str, timeout: float = 600, check: bool = True, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


def _apt(*packages: str) -> None:
    """Install Debian packages (root only: the test skips otherwise)."""
    if os.geteuid() != 0:
        pytest.skip(f"{', '.join(packages)} missing and this user cannot install them (not root)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    if _sh("apt-get", "install", "-y", *packages, check=False, env=env).returncode != 0:
        _sh("apt-get", "update", env=env)
        _sh("apt-get", "install", "-y", *packages, env=env)


@pytest.fixture(scope="module")
def compose() -> list[str]:
    """The Compose command (``docker compose`` v2, else ``docker-compose`` 1.29) with a running engine."""
    if shutil.which("dockerd") is None or shutil.which("docker") is None:
        _apt("docker.io")
    v2 = _sh("docker", "compose", "version", check=False).returncode == 0
    if not v2 and shutil.which("docker-compose") is None:
        _apt("docker-compose")
    if _sh("docker", "info", check=False, timeout=30).returncode != 0:
        if os.geteuid() != 0:
            pytest.skip("no Docker engine runs and this user cannot start one (not root)")
        log = Path("/tmp/pamcts-dockerd.log")
        with log.open("ab") as out:  # the engine outlives the test
            subprocess.Popen(["dockerd"], stdout=out, stderr=out, start_new_session=True)
        end = time.monotonic() + 60
        while _sh("docker", "info", check=False, timeout=30).returncode != 0:
            assert time.monotonic() < end, "dockerd did not start: " + log.read_text()[-2000:]
            time.sleep(1)
    return ["docker", "compose"] if v2 else ["docker-compose"]


def _base_image(tmp: Path) -> str:
    """``python:3.11-slim``: present, pulled, or built from Debian's packages."""
    if _sh("docker", "image", "inspect", BASE, check=False).returncode == 0:
        return "present"
    pull = _sh("docker", "pull", BASE, check=False, timeout=180)
    if pull.returncode == 0:
        return "pulled"
    why = (pull.stderr.strip().splitlines() or ["no reason given"])[-1]
    message = f"{BASE} cannot be pulled ({why}): building it from Debian's packages (debootstrap bookworm)"
    print(message, flush=True)
    warnings.warn(message, stacklevel=1)
    if shutil.which("debootstrap") is None:
        _apt("debootstrap")
    rootfs = tmp / "rootfs"
    _sh("debootstrap", "--variant=minbase", "--include=python3,python3-venv,ca-certificates", "bookworm",
        str(rootfs), MIRROR, timeout=900)
    tar = subprocess.Popen(["tar", "-C", str(rootfs), "-c", "."], stdout=subprocess.PIPE)
    _sh("docker", "import", "-", "pamcts-debian:bookworm", stdin=tar.stdout, timeout=300)
    assert tar.wait() == 0
    context = tmp / "base"  # the Dockerfile's context: this machine's CA bundle
    context.mkdir()
    shutil.copy(CA_BUNDLE, context / "ca-certificates.crt")
    _sh("docker", "build", "-t", BASE, "-f", str(ROOT / "deploy" / "python-base.Dockerfile"), str(context),
        env={**os.environ, "DOCKER_BUILDKIT": "0"})
    return "built from Debian packages"


def _torch_wheels(tmp: Path) -> Path | None:
    """A folder with the wheel this machine's pip resolves for torch==2.13.0, where that is a CPU build."""
    out = tmp / "wheels"
    got = _sh(sys.executable, "-m", "pip", "download", "--no-deps", "-q", "-d", str(out), "torch==2.13.0",
              check=False, timeout=900)
    wheels = list(out.glob("torch-*.whl")) if got.returncode == 0 else []
    return out if wheels and "+cpu" in wheels[0].name else None


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # no line per request
        pass


def _serve(folder: Path, host: str) -> tuple[http.server.ThreadingHTTPServer, str]:
    handler = functools.partial(_Quiet, directory=str(folder))
    server = http.server.ThreadingHTTPServer((host, 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://{host}:{server.server_address[1]}/"


def _gateway() -> str:
    """The host's address on Docker's default bridge, where a build's containers reach it."""
    gateway = _sh("docker", "network", "inspect", "bridge", "-f",
                  "{{range .IPAM.Config}}{{.Gateway}}{{end}}").stdout.strip()
    if not gateway:  # an engine that leaves it out: the bridge interface's own address
        out = _sh("ip", "-4", "-o", "addr", "show", "docker0").stdout
        gateway = re.search(r"inet (\d+\.\d+\.\d+\.\d+)/", out).group(1)
    return gateway


def _build(tmp: Path) -> None:
    """The project image, ``pamcts:0.1.0``, with the CPU torch."""
    args: list[str] = []
    server = None
    wheels = _torch_wheels(tmp)
    if wheels is not None:
        server, url = _serve(wheels, _gateway())
        args = ["--build-arg", f"TORCH_FIND_LINKS={url}"]
    try:
        _sh("docker", "build", "-t", "pamcts:0.1.0", *args, str(ROOT), timeout=1500,
            env={**os.environ, "DOCKER_BUILDKIT": "0"})
    finally:
        if server is not None:
            server.shutdown()
    version = _sh("docker", "run", "--rm", "--entrypoint", "python", "pamcts:0.1.0", "-c",
                  "import torch; print(torch.__version__, torch.version.cuda)").stdout.split()
    assert version[1] == "None", version  # the CPU build


class Project:
    """The compose project of the test: its commands, containers and a reader of ``watch``."""

    def __init__(self, compose: list[str]) -> None:
        self.base = [*compose, "-p", PROJECT, "-f", str(ROOT / "docker-compose.yml")]
        self.lines: queue.Queue = queue.Queue()
        self.seen: list[str] = []

    def run(self, *args: str, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess:
        return _sh(*self.base, *args, timeout=timeout, check=check, cwd=ROOT)

    def container(self, service: str) -> str:
        return self.run("ps", "-q", service).stdout.strip().splitlines()[0]

    def health(self, service: str) -> str:
        return _sh("docker", "inspect", "-f", "{{if .State.Health}}{{.State.Health.Status}}{{end}}",
                   self.container(service)).stdout.strip()

    def wait_healthy(self, services: tuple[str, ...], timeout_s: float) -> float:
        start = time.monotonic()
        while any(self.health(s) != "healthy" for s in services):
            assert time.monotonic() - start < timeout_s, {s: self.health(s) for s in services}
            time.sleep(1)
        return time.monotonic() - start

    def status(self, node: str) -> dict:
        out = self.run("exec", "-T", node, "pamcts", "health", "--node", node, "--run", "compose", "--connect",
                       "tls/router:7447")
        return json.loads(out.stdout.strip().splitlines()[-1])["status"]

    def watch(self) -> subprocess.Popen:
        p = subprocess.Popen([*self.base, "run", "--rm", "--no-deps", "-T", "agent", "watch", "--run", "compose",
                              "--every", "1", "--seconds", "300"], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=lambda: [self.lines.put(s.rstrip("\n")) for s in p.stdout], daemon=True).start()
        return p

    def kill(self, node: str) -> float:
        """SIGKILL the node's process; the time (monotonic) it was sent. Docker restarts it (on-failure)."""
        restarts = _restarts(self.container(node))
        sent = time.monotonic()
        self.run("exec", "-T", node, "python", "-c", KILL, node)
        end = time.monotonic() + 60
        while _restarts(self.container(node)) <= restarts:
            assert time.monotonic() < end, f"the killed {node} was not restarted"
            time.sleep(0.2)
        return sent

    def wait_line(self, pattern: re.Pattern, pred, timeout_s: float) -> re.Match | None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                continue
            self.seen.append(line)
            if (m := pattern.match(line)) and pred(m):
                return m
        return None


#: Run in a node's container: SIGKILL to its ``pamcts NODE`` process (PID 1 is Docker's init, which then exits).
KILL = ("import os, signal, sys\n"
        "for p in os.listdir('/proc'):\n"
        "    if p.isdigit() and int(p) not in (1, os.getpid()):\n"
        "        cmd = open(f'/proc/{p}/cmdline', 'rb').read().split(b'\\0')\n"
        "        if sys.argv[1].encode() in cmd and any(c.endswith(b'pamcts') for c in cmd):\n"
        "            os.kill(int(p), signal.SIGKILL)\n")


def _time(stamp: str) -> float:
    """An engine's RFC 3339 time (nanoseconds) as a POSIX time."""
    import datetime

    stamp = re.sub(r"(\.\d{6})\d*", r"\1", stamp.strip()).replace("Z", "+00:00")
    return datetime.datetime.fromisoformat(stamp).timestamp()


def _start_to_ready(container: str, node: str) -> float:
    """Seconds from the container's (latest) start to its node's ``ready`` log line (models loaded, warm)."""
    started = _time(_sh("docker", "inspect", "-f", "{{.State.StartedAt}}", container).stdout)
    lines = _sh("docker", "logs", "-t", container).stderr.splitlines()
    ready = [_time(line.split()[0]) for line in lines if f"{node}: ready" in line]
    return round(max(ready) - started, 2)


@pytest.mark.slow
def test_compose_up_inject_new_alpha_kill_and_back_with_the_change_kept(compose, tmp_path: Path) -> None:
    print(f"base image {BASE}: {_base_image(tmp_path)}", flush=True)
    _build(tmp_path)
    project = Project(compose)
    project.run("down", "-v", check=False)
    watch = None
    try:
        project.run("up", "-d", "--no-build", timeout=600)  # 1.29 has no --wait: the health is polled
        timings = {"up_to_healthy_s": round(project.wait_healthy(('router', 'simulator', 'detector', 'agent'), 300), 1)}
        timings["first_start_to_ready_s"] = {n: _start_to_ready(project.container(n), n)
                                             for n in ("simulator", "detector", "agent")}
        watch = project.watch()
        decision = re.compile(r"^\s*\d+\s+\d+\s+\d+\s+[\d.]+\s+\d+\s+[\d.]+\s+(yes|NO)\s+v(\d+)")
        first = project.wait_line(decision, lambda m: True, 120)
        assert first, "no decisions watched:\n" + "\n".join(project.seen[-20:])
        before = int(first.group(2))

        inj = project.run("run", "--rm", "--no-deps", "-T", "-e", "ZENOH_CONFIG=/etc/pamcts/certs/operator.json5",
                          "agent", "inject", "--run", "compose", "--env", "frozenlake", "--set", "p=19/30")
        res = json.loads(inj.stdout.strip().splitlines()[-1])
        assert res["applied"] is True and abs(res["params"]["slip"][0] - 19 / 30) < 1e-9, res
        alpha = re.compile(r"^\* α = ([\d.]+) for v(\d+) ")
        got = project.wait_line(alpha, lambda m: int(m.group(2)) > before, 120)
        assert got, "no α selected after the change:\n" + "\n".join(project.seen[-30:])

        viewer = project.run("run", "--rm", "--no-deps", "-T", "-e", "ZENOH_CONFIG=/etc/pamcts/certs/viewer.json5",
                             "agent", "inject", "--run", "compose", "--env", "frozenlake", "--set", "p=1/3",
                             check=False)
        assert viewer.returncode == 2, viewer.stdout + viewer.stderr  # the viewer may not change the plant

        version = project.status("simulator")["params_version"]
        for node in ("simulator", "agent"):  # each killed, restarted by Docker, deciding again
            sent = project.kill(node)
            time.sleep(0.3)  # decisions already on their way
            while not project.lines.empty():
                project.seen.append(project.lines.get())
            again = project.wait_line(decision, lambda m: True, 120)
            assert again, f"no decision after the {node} was killed:\n" + "\n".join(project.seen[-20:])
            timings[f"{node}_kill_to_deciding_s"] = round(time.monotonic() - sent, 2)
            timings[f"{node}_restart_to_ready_s"] = _start_to_ready(project.container(node), node)
        back = project.status("simulator")
        assert back["params_version"] == version and abs(back["params"]["slip"][0] - 19 / 30) < 1e-9, back
        agent = project.status("agent")  # the agent took the change up again (state dir), with its α
        assert abs(agent["params"]["slip"][0] - 19 / 30) < 0.15 and agent["alpha"] is not None, agent
        timings["compose"] = _sh(*compose, "version").stdout.splitlines()[0]
        timings["engine"] = _sh("docker", "version", "-f", "{{.Server.Version}}").stdout.strip()
        print(json.dumps(timings), flush=True)
        if os.environ.get("PAMCTS_ENGINE_OUT"):  # the numbers of docs/compose.md
            out = {"command": f"PAMCTS_ENGINE_OUT={os.environ['PAMCTS_ENGINE_OUT']} .venv/bin/python -m pytest -q -s "
                              "tests/e2e/test_compose_engine.py", **timings}
            Path(os.environ["PAMCTS_ENGINE_OUT"]).write_text(json.dumps(out, indent=1) + "\n")
    except BaseException:
        print(project.run("logs", "--tail", "40", check=False).stdout[-6000:])
        raise
    finally:
        if watch is not None:
            watch.kill()
        t0 = time.monotonic()
        project.run("down", "-v", timeout=180, check=False)
        print(f"down in {time.monotonic() - t0:.1f} s")


def _restarts(container: str) -> int:
    return int(_sh("docker", "inspect", "-f", "{{.RestartCount}}", container).stdout.strip() or 0)
