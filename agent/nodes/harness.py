"""The node harness: Zenoh topologies on free 127.0.0.1 ports, for the demo, the tests and the benchmarks.

* spawned nodes: :func:`free_port` for a listening endpoint, :func:`spawn_cli` for ``python -m agent.cli
  ...`` in a session of its own, :func:`wait_for_port` until the listener accepts, :func:`stop_children`
  to end them (SIGTERM, then SIGKILL);
* nodes in this process: :class:`Topology`, a listening session plus peers connecting to it, with nodes
  served on threads and everything closed at the end;
* waiting: :func:`wait_for` (a predicate, polled) and :func:`node_status` (a node's status queryable).

Every session it opens has multicast scouting off: nothing leaves 127.0.0.1.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from agent.nodes.runtime import open_session, query_status, zenoh_config


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def wait_for_port(ep: str, timeout_s: float = 60.0) -> None:
    """Block until something accepts TCP connections on ``tcp/HOST:PORT`` (a node still importing
    its libraries on a busy machine can take seconds to listen)."""
    host, port = ep.split("/", 1)[1].rsplit(":", 1)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with socket.create_connection((host, int(port)), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"nothing listens on {ep} after {timeout_s:.0f} s")


def spawn_cli(args: list[str], env: Mapping[str, str] | None = None) -> subprocess.Popen:
    """``python -m agent.cli ARGS`` in a process group of its own, stdout and stderr piped as text; ``env``:
    its whole environment (None: this process's)."""
    return subprocess.Popen([sys.executable, "-m", "agent.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=None if env is None else dict(env))


def stop_children(children: list[subprocess.Popen], timeout_s: float = 3.0) -> None:
    """SIGTERM every child, wait, SIGKILL what is left: no orphans."""
    for c in children:
        if c.poll() is None:
            c.send_signal(signal.SIGTERM)
    end = time.monotonic() + timeout_s
    for c in children:
        try:
            c.wait(max(0.05, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()


def wait_for(pred: Callable[[], bool], timeout: float = 20.0) -> bool:
    """Whether ``pred()`` came true within ``timeout`` seconds (polled every 50 ms)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def node_status(session: Any, run: str, node: str, timeout_s: float = 20.0) -> Any:
    """The ``NodeStatus`` of ``node`` in ``run``; AssertionError naming the node when none answers."""
    st = query_status(session, run, node, timeout_s=timeout_s)
    if st is None:
        raise AssertionError(f"no status from {node}")
    return st


class Topology:
    """A listening session plus any number of peers connecting to it, and nodes served on threads of this
    process; :meth:`close` stops the nodes and closes every session."""

    def __init__(self) -> None:
        self.ep = f"tcp/127.0.0.1:{free_port()}"
        self.sessions: list = []
        self.nodes: list = []
        self.threads: list[threading.Thread] = []
        self.stop = threading.Event()

    def session(self, listen: bool = False) -> Any:
        """A new session: the listening one (``listen``), else a peer connecting to it."""
        s = open_session(zenoh_config("peer", None if listen else [self.ep], [self.ep] if listen else None))
        self.sessions.append(s)
        return s

    def start(self, node: Any) -> None:
        """Serve ``node`` on a thread until :meth:`close`; what ``serve`` returns lands in ``thread.result``."""
        self.nodes.append(node)
        result: dict = {}
        t = threading.Thread(target=lambda: result.update(node.serve(self.stop) or {}), daemon=True)
        t.result = result
        t.start()
        self.threads.append(t)

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(5)
        for n in self.nodes:
            n.close()
        for s in self.sessions:
            try:
                s.close()
            except Exception:  # noqa: BLE001 - a session already closed by its node
                pass


__all__ = ["Topology", "free_port", "node_status", "spawn_cli", "stop_children", "wait_for", "wait_for_port"]
