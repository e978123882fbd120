"""Zenoh sessions and the node plumbing every node shares.

* :func:`zenoh_config` builds the session config from CLI flags and the ``ZENOH_CONNECT`` /
  ``ZENOH_MODE`` / ``ZENOH_CONFIG`` environment variables (a JSON5 file, e.g. with TLS or
  user/password authentication; flags override it). Nodes listen on 127.0.0.1 by default;
  multicast scouting is off unless the config file turns it on.
* :class:`NodeCore` owns the session, a liveliness token, a status queryable and the counters of
  received and rejected messages. Subscriber callbacks only decode, validate and hand the message
  over (``on_message``); the node's own loop does the work, so a slow step never stalls the session.
"""

from __future__ import annotations

import json
import logging
import os
import re
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agent.envs.registry import RegistryValidator
from agent.errors import StartupError
from schemas import keys
from schemas.messages import Message, NodeStatus
from schemas.params import install_validator
from schemas.wire import CONTENT_TYPE, MAX_PAYLOAD, WireError, decode, encode

log = logging.getLogger("pamcts")

install_validator(RegistryValidator())  # every message a node decodes is checked against its environment's spec

#: Fast reconnection (facts.md: ~0.2 s instead of ~4 s after a peer returns).
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}


def _split(value: str | None) -> list[str]:
    return [v.strip() for v in (value or "").split(",") if v.strip()]


#: Zenoh locators this build can use: ``<protocol>/<address>[?<metadata>][#<config>]``.
ENDPOINT_FORMS = "tcp/HOST:PORT, udp/HOST:PORT, tls/HOST:PORT, quic/HOST:PORT, ws/HOST:PORT, unixsock-stream/PATH"
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.%\w]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")
RUN_FORM = "1-64 characters from A-Z a-z 0-9 _ - (one key-expression chunk: no /, *, $, ?, # or space)"
_RUN = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")  # the same as schemas.messages.Run


def check_run(run: Any, field: str = "run") -> str:
    """A run name, which is one chunk of every key expression ``pamcts/<run>/…``; ParamError otherwise."""
    from agent.models import ParamError

    if not isinstance(run, str) or not _RUN.match(run):
        raise ParamError(field, f"{run!r} is not a valid run name; accepted: {RUN_FORM}")
    return run


def check_endpoints(endpoints: list[str], field: str) -> list[str]:
    """Zenoh endpoints, checked before Zenoh sees them (its errors name Rust source files)."""
    for ep in endpoints:
        proto, sep, rest = ep.partition("/")
        address = re.split(r"[?#]", rest, maxsplit=1)[0]
        if proto == "unixsock-stream" and address:
            continue
        m = _HOST_PORT.match(address) if sep and proto in ("tcp", "udp", "tls", "quic", "ws") else None
        if m is None or not 0 <= int(m.group(2)) <= 65535:
            raise StartupError(f"{field}: endpoint {ep!r} is not a Zenoh locator; accepted: {ENDPOINT_FORMS}")
    return endpoints


def zenoh_config(mode: str | None = None, connect: list[str] | None = None, listen: list[str] | None = None,
                 config_file: str | None = None, env: dict[str, str] | None = None) -> Any:
    """The ``zenoh.Config`` of a node: file (``--config`` / ``ZENOH_CONFIG``), then env, then flags."""
    import zenoh

    env = dict(os.environ if env is None else env)
    path = config_file or env.get("ZENOH_CONFIG")
    if path:
        try:
            text = Path(path).read_text()
            cfg = zenoh.Config.from_json5(text)
        except OSError as e:
            raise StartupError(f"ZENOH_CONFIG {path}: {e.strerror}") from None
        except Exception as e:  # zenoh raises ZError for a bad file
            raise StartupError(f"ZENOH_CONFIG {path}: not a valid Zenoh JSON5 config ({e})") from None
        _relative_to(cfg, Path(path).parent)
    else:
        cfg = zenoh.Config.from_json5(json.dumps({"scouting": {"multicast": {"enabled": False}}}))
    mode = mode or env.get("ZENOH_MODE") or (None if path else "peer")
    if connect:
        check_endpoints(connect, "--connect")
    else:
        connect = check_endpoints(_split(env.get("ZENOH_CONNECT")), "ZENOH_CONNECT") or None
    if listen is not None:
        check_endpoints(listen, "--listen")
    if mode is not None:
        if mode not in ("peer", "client", "router"):
            raise StartupError(f"mode: {mode!r}; accepted: peer, client, router")
        cfg.insert_json5("mode", json.dumps(mode))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
        cfg.insert_json5("connect/retry", json.dumps(RETRY))
    if listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    elif not path and mode != "client":
        cfg.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    if mode == "client":
        cfg.insert_json5("connect/timeout_ms", json.dumps(3000))
    return cfg


#: The file paths of a Zenoh config's TLS section (certificates and keys).
TLS_FILES = ("root_ca_certificate", "listen_private_key", "listen_certificate", "connect_private_key",
             "connect_certificate")


def _relative_to(cfg: Any, folder: Path) -> None:
    """Take a config file's relative TLS file paths from the file's own folder (as ``pamcts certs`` writes
    them), so the folder of a role's config can be moved or mounted anywhere."""
    for name in TLS_FILES:
        key = f"transport/link/tls/{name}"
        value = json.loads(cfg.get_json(key))
        if isinstance(value, str) and value and not Path(value).is_absolute():
            cfg.insert_json5(key, json.dumps(str((folder / value).resolve())))


def peer_endpoints(mode: str | None, connect: list[str] | None, env: dict[str, str] | None = None) -> list[str]:
    """The endpoints a peer-mode session (``mode``, else ``ZENOH_MODE``, else peer) is told to connect to
    (``connect``, else ``ZENOH_CONNECT``); none in client or router mode, where Zenoh itself refuses to start
    without its router."""
    env = dict(os.environ if env is None else env)
    if (mode or env.get("ZENOH_MODE") or "peer") != "peer":
        return []
    return list(connect or _split(env.get("ZENOH_CONNECT")))


def unreachable(endpoints: list[str], timeout_s: float = 0.5) -> list[str]:
    """The ``tcp/`` and ``tls/`` endpoints of ``endpoints`` where nothing accepts a TCP connection now (a peer's
    connect to them is retried by Zenoh in silence)."""
    import socket

    dead = []
    for ep in endpoints:
        m = re.fullmatch(r"(?:tcp|tls)/\[?([^\]]+?)\]?:(\d+)(?:[?#].*)?", ep)
        if m is None:
            continue
        try:
            socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout_s).close()
        except OSError:
            dead.append(ep)
    return dead


def open_session(cfg: Any) -> Any:
    """``zenoh.open`` with start-up failures turned into :class:`StartupError`."""
    import zenoh

    try:
        return zenoh.open(cfg)
    except Exception as e:
        text = str(e)
        text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", text).strip()  # Zenoh appends Rust source paths
        if "Address already in use" in text:
            raise StartupError(f"listen: address already in use ({text})") from None
        m = re.search(r"Unable to connect to any of \[(.*?)\]", text)
        if m:
            eps = ", ".join(re.findall(r"\w+\(([^()]*)\)", m.group(1))) or m.group(1)
            raise StartupError(f"connect: cannot reach the router at {eps} (client mode; is it running and "
                               "listening there?)") from None
        raise StartupError(f"zenoh: cannot open the session ({text})") from None


def query_status(session: Any, run: str, node: str, timeout_s: float = 1.0) -> NodeStatus | None:
    """Ask ``node``'s status queryable, retrying until ``timeout_s``; None if nobody answers validly."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            replies = list(session.get(keys.status(run, node), timeout=min(1.0, max(0.1, timeout_s))))
        except Exception:
            replies = []
        for reply in replies:
            if reply.ok is not None:
                try:
                    return decode(NodeStatus, reply.ok.payload.to_bytes())
                except WireError:
                    pass
        if time.monotonic() >= end:
            return None
        time.sleep(0.1)


class RateLimitedLog:
    """Log at most one line per reason per ``period_s`` (a flood must not flood the log)."""

    def __init__(self, period_s: float = 5.0) -> None:
        self.period_s = period_s
        self.last: dict[str, float] = {}
        self.suppressed: Counter[str] = Counter()

    def warn(self, reason: str, text: str) -> None:
        now = time.monotonic()
        if now - self.last.get(reason, -1e9) >= self.period_s:
            extra = f" (+{self.suppressed[reason]} more)" if self.suppressed[reason] else ""
            log.warning("%s%s", text, extra)
            self.last[reason] = now
            self.suppressed[reason] = 0
        else:
            self.suppressed[reason] += 1


class NodeCore:
    """Session, liveliness token, status queryable, and counted decoding of incoming messages."""

    def __init__(self, node: str, run: str, session: Any) -> None:
        check_run(run)
        self.node, self.run, self.session = node, run, session
        self.lock = threading.Lock()
        self.received = 0
        self.rejected: Counter[str] = Counter()
        self.status_fields: dict[str, Any] = {}
        self.rlog = RateLimitedLog()
        self._subs: list[Any] = []
        self._pubs: dict[str, Any] = {}
        self.closed = False
        self.token: Any = None
        self._status_q = session.declare_queryable(keys.status(run, node), self._answer_status)

    def ready(self) -> None:
        """Declare the liveliness token: call once the node can do its job (models loaded, warm).

        Start-up is over then, so what it built is first frozen out of the garbage collector's reach
        (:func:`agent.nodes.realtime.settle_gc`) — before the token, so the collection itself (~70 ms) delays
        no peer that starts its clock on seeing the token.
        """
        if self.token is None:
            from agent.nodes.realtime import settle_gc

            settle_gc()
            self.token = self.session.liveliness().declare_token(keys.alive(self.run, self.node))
            log.info("%s: ready (run %s)", self.node, self.run)

    def watch_peers(self, on_change: Callable[[str, bool], None] | None = None) -> None:
        """Log (and report to ``on_change(node, alive)``) when another node of the run appears or dies."""

        def callback(sample: Any) -> None:
            node = str(sample.key_expr).rsplit("/", 1)[-1]
            if node == self.node:
                return
            alive = str(sample.kind).endswith("PUT")
            log.log(logging.INFO if alive else logging.WARNING, "%s: %s %s", self.node, node,
                    "is up" if alive else "is gone")
            with self.lock:
                self.peers[node] = alive
            if on_change is not None:
                on_change(node, alive)

        self.peers: dict[str, bool] = {}
        self._subs.append(self.session.liveliness().declare_subscriber(f"pamcts/{self.run}/alive/*", callback,
                                                                        history=True))

    def status(self) -> NodeStatus:
        with self.lock:
            return NodeStatus(run=self.run, node=self.node, received=self.received, rejected=dict(self.rejected),
                              **self.status_fields)

    def _answer_status(self, query: Any) -> None:
        try:
            query.reply(keys.status(self.run, self.node), encode(self.status()), encoding=CONTENT_TYPE)
        except Exception as e:  # a status reply must never take the node down
            self.rlog.warn("status", f"{self.node}: status reply failed: {e}")

    def reject(self, reason: str, detail: str) -> None:
        with self.lock:
            self.rejected[reason] += 1
        self.rlog.warn(reason, f"{self.node}: rejected message ({reason}): {detail}")

    def subscribe(self, key: str, cls: type[Message], on_message: Callable[[Any], None]) -> None:
        """Decode and validate on the Zenoh thread; hand valid messages to ``on_message``."""

        def callback(sample: Any) -> None:
            with self.lock:
                self.received += 1
            size = len(sample.payload)
            if size > MAX_PAYLOAD:  # refused before it is copied out of Zenoh's buffer
                self.reject("oversized", f"{size} bytes > {MAX_PAYLOAD}")
                return
            try:
                msg = decode(cls, sample.payload.to_bytes())
            except WireError as e:
                self.reject(e.reason, e.detail)
                return
            if getattr(msg, "run", self.run) != self.run:
                self.reject("wrong-run", f"run {msg.run!r}")
                return
            try:
                on_message(msg)
            except Exception as e:  # a handler bug must not kill the subscriber thread
                self.reject("handler-error", f"{type(e).__name__}: {e}")

        self._subs.append(self.session.declare_subscriber(key, callback))

    def publish(self, key: str, msg: Message) -> None:
        """Publish ``msg`` on ``key``; nothing once :meth:`close` began (a node loop's last message of a shutdown)."""
        import zenoh

        if self.closed:
            return
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.session.declare_publisher(
                key, encoding=CONTENT_TYPE, congestion_control=zenoh.CongestionControl.BLOCK)
        try:
            pub.put(encode(msg))
        except zenoh.ZError:
            if not self.closed:  # the publisher went with a close that raced this put: nothing to send to
                raise

    def close(self) -> None:
        """Undeclare everything and close the session (a session left open hangs the process at exit)."""
        self.closed = True
        for obj in [*self._subs, *self._pubs.values(), self._status_q, *([self.token] if self.token else [])]:
            try:
                obj.undeclare()
            except Exception:
                pass
        try:
            self.session.close()
        except Exception:
            pass
