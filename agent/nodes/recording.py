"""Record every message of a run to MCAP, read a recording back, and replay it on another run name.

A recording is an MCAP file with one channel per key (topic ``pamcts/<run>/sim/state`` …), whose
schema is the message type with its JSON Schema (``pamcts.State`` …) and whose message encoding is
msgpack: the payload bytes exactly as they were received. Each message's log time is when the
recorder received it; its publish time is the message's own ``wall_time`` where it has one (the
log time otherwise). Liveliness tokens are recorded as ``pamcts.Liveliness`` messages on
``pamcts/<run>/alive/<node>`` and the nodes' status replies (asked every ``status_every_s``) on
``pamcts/<run>/<node>/status``. The params in force and the latest estimate when it starts are asked of the
simulator and the detector and recorded on their topics. The metadata record ``pamcts`` holds the run name, the pamcts
version, the environment and the start time; ``pamcts.summary`` the counts at the end.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import msgpack

from agent import __version__
from agent.models import ParamError
from agent.nodes.runtime import RateLimitedLog, check_run
from schemas import KEY_EXPRS, MESSAGES, json_schema, keys
from schemas.wire import CONTENT_TYPE, WireError, decode

log = logging.getLogger("pamcts.record")

MESSAGE_ENCODING = "msgpack"
LIVELINESS = "liveliness"
#: Chunks are small so that a recorder killed without warning (SIGKILL) loses at most a few seconds.
CHUNK_BYTES = 32 * 1024
FLUSH_S = 0.5

LIVELINESS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "Liveliness",
    "description": "A node's liveliness token pamcts/<run>/alive/<node>: alive when it appeared, not when it went",
    "type": "object",
    "properties": {"node": {"type": "string"}, "alive": {"type": "boolean"}},
    "required": ["node", "alive"],
    "additionalProperties": False,
}
#: The part of each key after ``pamcts/<run>/`` -> the message kind (``{node}/status`` is matched apart).
_SUFFIXES = {expr.split("/", 2)[2]: kind for kind, expr in KEY_EXPRS.items() if "{node}" not in expr}


def kind_of(key: str, run: str) -> str | None:
    """The message kind published on ``key`` of ``run`` (``liveliness`` for a token); None for a key
    the wire contract does not define."""
    rest = key.removeprefix(f"pamcts/{run}/")
    if rest in _SUFFIXES:
        return _SUFFIXES[rest]
    head, _, tail = rest.partition("/")
    if tail == "status" and head in keys.NODES:
        return "node_status"
    if head == "alive" and tail in keys.NODES:
        return LIVELINESS
    return None


def message_schemas(params: Mapping[str, dict] | None = None,
                    change_keys: Mapping[str, Any] | None = None) -> dict[str, dict]:
    """kind -> the JSON Schema a recording stores for it (``params``, ``change_keys``: see
    :func:`schemas.json_schema`)."""
    out = {kind: json_schema(kind, params, change_keys) for kind in MESSAGES}
    out[LIVELINESS] = LIVELINESS_SCHEMA
    return out


def schema_name(kind: str) -> str:
    return "pamcts.Liveliness" if kind == LIVELINESS else f"pamcts.{MESSAGES[kind].__name__}"


def _wall_ns(data: bytes) -> int | None:
    """The payload's ``wall_time`` in ns since the epoch, if it is a msgpack map with one."""
    try:
        obj = msgpack.unpackb(data, raw=False)
    except Exception:  # a malformed payload is recorded as received, without a publish time
        return None
    t = obj.get("wall_time") if isinstance(obj, dict) else None
    return int(t * 1e9) if isinstance(t, int | float) and not isinstance(t, bool) and 0 < t < 1e11 else None


class Recorder:
    """Writes every message of ``run`` seen on ``session`` to the MCAP file ``path`` until :meth:`close`.

    Zenoh callbacks only stamp the receive time and queue the sample; a writer thread of its own
    registers channels, checks each payload against its message type (an invalid one is still
    recorded as received, and counted per reason) and writes it.
    """

    def __init__(self, session: Any, run: str, path: str, *, schemas: Mapping[str, dict] | None = None,
                 env: str | None = None, status_every_s: float = 1.0) -> None:
        from mcap.writer import CompressionType, Writer

        check_run(run)
        if not 0 <= status_every_s <= 3600:
            raise ParamError("--status-every", f"{status_every_s!r} is outside the accepted range [0, 3600] seconds")
        try:
            self._file = open(path, "wb")  # noqa: SIM115 (closed by close())
        except OSError as e:
            raise ParamError("--out", f"{path}: {e.strerror}") from None
        self.session, self.run, self.path, self.env = session, run, path, env
        self.schemas = dict(schemas or message_schemas())
        self.started_ns = time.time_ns()
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"pamcts {__version__}")
        self._writer.add_metadata("pamcts", {
            "run": run, "pamcts_version": __version__, "env": env or "",
            "start_time": datetime.fromtimestamp(self.started_ns / 1e9, UTC).isoformat(),
            "start_time_ns": str(self.started_ns), "message_encoding": MESSAGE_ENCODING})
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str | None]] = {}
        self._sequence: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()  # topic -> messages written
        self.invalid: Counter[str] = Counter()  # reason -> payloads that are not a valid message
        self.write_errors = 0
        self._rlog = RateLimitedLog()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = threading.Event()
        self._writer_thread = threading.Thread(target=self._drain, name="pamcts-record", daemon=True)
        self._writer_thread.start()
        self._subs = [session.declare_subscriber(f"pamcts/{run}/**", self._on_sample),
                      session.liveliness().declare_subscriber(keys.alive(run, "*"), self._on_token, history=True)]
        self._snapshot()
        self._poller = None
        if status_every_s > 0:
            self._poller = threading.Thread(target=self._poll_status, args=(status_every_s,), daemon=True,
                                            name="pamcts-record-status")
            self._poller.start()

    # -- Zenoh callbacks: stamp and hand over -----------------------------------------------------
    def _snapshot(self) -> None:
        """Record what is in force as the recording starts: the simulator's true params and the detector's latest
        estimate (their queryables' replies, on their own topics), which were published before it joined."""
        for key in (keys.true_params(self.run), keys.estimate(self.run)):
            try:
                replies = list(self.session.get(key, timeout=1.0))
            except Exception as e:  # the session is closing
                log.debug("record: %s not asked: %s", key, e)
                continue
            for r in replies:
                if r.ok is not None:
                    self._queue.put((time.time_ns(), str(r.ok.key_expr), r.ok.payload.to_bytes()))

    def _on_sample(self, sample: Any) -> None:
        self._queue.put((time.time_ns(), str(sample.key_expr), sample.payload.to_bytes()))

    def _on_token(self, sample: Any) -> None:
        key = str(sample.key_expr)
        alive = str(sample.kind).endswith("PUT")
        data = msgpack.packb({"node": key.rsplit("/", 1)[-1], "alive": alive}, use_bin_type=True)
        self._queue.put((time.time_ns(), key, data))

    def _poll_status(self, every_s: float) -> None:
        while not self._closed.wait(every_s):
            try:
                replies = list(self.session.get(keys.status(self.run, "*"), timeout=min(1.0, every_s)))
            except Exception:  # the session is closing
                return
            for r in replies:
                if r.ok is not None:
                    self._queue.put((time.time_ns(), str(r.ok.key_expr), r.ok.payload.to_bytes()))

    # -- the writer thread ------------------------------------------------------------------------
    def _channel(self, key: str) -> tuple[int, str | None]:
        if key not in self._channels:
            kind = kind_of(key, self.run)
            schema_id = 0
            if kind is not None:
                if kind not in self._schema_ids:
                    self._schema_ids[kind] = self._writer.register_schema(
                        schema_name(kind), "jsonschema", json.dumps(self.schemas[kind]).encode())
                schema_id = self._schema_ids[kind]
            meta = {"kind": kind or "", "key_expr": KEY_EXPRS.get(kind or "", key), "content_type": CONTENT_TYPE}
            self._channels[key] = (self._writer.register_channel(key, MESSAGE_ENCODING, schema_id, meta), kind)
        return self._channels[key]

    def _check(self, key: str, kind: str | None, data: bytes) -> None:
        if kind not in MESSAGES:
            return
        try:
            msg = decode(MESSAGES[kind], data)
        except WireError as e:
            self.invalid[e.reason] += 1
            self._rlog.warn(e.reason, f"record: invalid message on {key} (recorded as received): {e}")
            return
        if self.env is None and isinstance(getattr(msg, "env", None), str):
            self.env = msg.env

    def _drain(self) -> None:
        last_flush = time.monotonic()
        while True:
            item = self._queue.get()
            if item is None:
                return
            log_ns, key, data = item
            try:
                self._write(log_ns, key, data)
                if time.monotonic() - last_flush > FLUSH_S:
                    self._file.flush()
                    last_flush = time.monotonic()
            except OSError as e:  # a full disk: count and say so, and keep the queue drained
                self.write_errors += 1
                self._rlog.warn("write", f"record: cannot write {self.path}: {e}")

    def _write(self, log_ns: int, key: str, data: bytes) -> None:
        channel, kind = self._channel(key)
        self._check(key, kind, data)
        seq = self._sequence[key] = self._sequence[key] + 1
        self._writer.add_message(channel, log_time=log_ns, data=data, publish_time=_wall_ns(data) or log_ns,
                                 sequence=seq & 0xFFFFFFFF)
        self.counts[key] += 1

    def close(self) -> dict[str, Any]:
        """Stop recording and finalize the file (summary, indexes, footer); returns the counts."""
        if self._closed.is_set():
            return self.summary()
        self._closed.set()
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        if self._poller is not None:
            self._poller.join(2.0)
        self._queue.put(None)
        self._writer_thread.join()
        self.ended_ns = time.time_ns()
        self._writer.add_metadata("pamcts.summary", {
            "env": self.env or "", "end_time_ns": str(self.ended_ns), "messages": str(sum(self.counts.values())),
            "invalid": json.dumps(dict(self.invalid))})
        self._writer.finish()
        self._file.close()
        return self.summary()

    def summary(self) -> dict[str, Any]:
        return {"out": self.path, "run": self.run, "env": self.env, "messages": sum(self.counts.values()),
                "topics": dict(self.counts), "invalid": dict(self.invalid), "write_errors": self.write_errors}


# -- reading ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecordedMessage:
    """One recorded message: its topic (the key), kind, log and publish times (ns) and payload bytes."""

    topic: str
    kind: str | None
    log_ns: int
    publish_ns: int
    data: bytes


@dataclass
class Recording:
    """What :func:`read_recording` found: the run, the metadata records, the messages in log-time order."""

    path: str
    run: str
    metadata: dict[str, dict[str, str]]
    messages: list[RecordedMessage]
    truncated: bool = False
    schemas: dict[str, tuple[str, bytes]] = field(default_factory=dict)  # topic -> (schema name, JSON Schema)
    _decoded: dict[str, list] = field(default_factory=dict, repr=False)

    @property
    def env(self) -> str | None:
        found = self.metadata.get("pamcts.summary", {}).get("env") or self.metadata.get("pamcts", {}).get("env")
        return found or next((m.env for _, m in self.decoded("state")), None)

    def answered(self, slack_s: float = 1.0) -> list[tuple[RecordedMessage, Any, RecordedMessage | None, Any]]:
        """Each valid decision with the state it answers: ``(decision record, decision, state record, state)``
        (state None when it was not recorded). The state is the latest one of the decision's episode and step
        logged before the decision, or up to ``slack_s`` after it: samples from two peers reach the
        recorder on two threads, so a decision can be logged a little before its state."""
        import bisect

        by_step: dict[tuple[int, int], list[tuple[int, RecordedMessage, Any]]] = {}
        for r, s in self.decoded("state"):
            by_step.setdefault((s.episode, s.step), []).append((r.log_ns, r, s))
        out = []
        for r, d in self.decoded("decision"):
            cands = by_step.get((d.episode, d.step), [])
            i = bisect.bisect_right([c[0] for c in cands], r.log_ns + int(slack_s * 1e9))
            _, sr, s = cands[i - 1] if i else (0, None, None)
            out.append((r, d, sr, s))
        return out

    def decoded(self, kind: str) -> list[tuple[RecordedMessage, Any]]:
        """The valid messages of ``kind`` with their records, in log-time order (invalid ones left out)."""
        if kind not in self._decoded:
            out = []
            for r in self.messages:
                if r.kind == kind:
                    try:
                        out.append((r, decode(MESSAGES[kind], r.data)))
                    except WireError:
                        continue
            self._decoded[kind] = out
        return self._decoded[kind]


def read_recording(path: str, field_name: str = "recording") -> Recording:
    """Read a recording made by :class:`Recorder`; ParamError naming ``field_name`` for a missing file, a
    file that is not MCAP, or an MCAP file that is not a pamcts recording. A file cut short (the
    recorder was killed) is read up to the last complete chunk, with ``truncated`` set."""
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    p = Path(path)
    if not p.is_file():
        raise ParamError(field_name, f"{path}: no such file")
    if p.stat().st_size == 0:
        raise ParamError(field_name, f"{path} is empty (0 bytes): not a recording (a recorder that never started "
                                     "writing, or a file cut to nothing)")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    metadata: dict[str, dict[str, str]] = {}
    raw: list[tuple[int, Message]] = []
    truncated = False
    with p.open("rb") as f:
        try:
            for rec in StreamReader(f, record_size_limit=1 << 30).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    raw.append((rec.log_time, rec))
                elif isinstance(rec, Metadata):
                    metadata.setdefault(rec.name, {}).update(rec.metadata)
        except InvalidMagic:
            raise ParamError(field_name, f"{path} is not an MCAP file (no MCAP magic at its start)") from None
        except (McapError, EOFError, ValueError, OSError, KeyError, IndexError) as e:
            truncated = True  # the file ends mid-record: keep what was read
            log.warning("%s: cut short (%s); read %d messages", path, type(e).__name__, len(raw))
        except Exception as e:  # struct.error and friends from a corrupt record
            truncated = True
            log.warning("%s: unreadable after %d messages (%s)", path, len(raw), e)
    if "pamcts" not in metadata or "run" not in metadata["pamcts"]:
        raise ParamError(field_name, f"{path} is an MCAP file but not a pamcts recording (no 'pamcts' metadata "
                                     "with the run name)")
    raw.sort(key=lambda x: x[0])
    messages = [RecordedMessage(channels[m.channel_id].topic, channels[m.channel_id].metadata.get("kind") or None,
                                m.log_time, m.publish_time, m.data) for _, m in raw if m.channel_id in channels]
    by_topic = {c.topic: (schemas[c.schema_id].name, schemas[c.schema_id].data) for c in channels.values()
                if c.schema_id in schemas}
    return Recording(str(p), metadata["pamcts"]["run"], metadata, messages, truncated, by_topic)


def write_json_copy(rec: Recording, path: str) -> int:
    """Write ``rec`` again with JSON message encoding (schemas, metadata and times as recorded), for tools that
    decode JSON but not msgpack; returns the messages written (a payload that is not msgpack is left out)."""
    from mcap.writer import Writer

    try:
        f = open(path, "wb")  # noqa: SIM115 (closed below)
    except OSError as e:
        raise ParamError("--foxglove", f"{path}: {e.strerror}") from None
    with f:
        w = Writer(f)
        w.start(profile="", library=f"pamcts {__version__}")
        for name, data in rec.metadata.items():
            w.add_metadata(name, {**data, "message_encoding": "json"} if name == "pamcts" else data)
        schema_ids: dict[str, int] = {}
        channels: dict[str, int] = {}
        written = 0
        for m in rec.messages:
            try:
                text = json.dumps(msgpack.unpackb(m.data, raw=False), allow_nan=False)
            except (ValueError, TypeError, msgpack.UnpackException):
                continue
            if m.topic not in channels:
                name, schema = rec.schemas.get(m.topic, ("", b""))
                if name and name not in schema_ids:
                    schema_ids[name] = w.register_schema(name, "jsonschema", schema)
                channels[m.topic] = w.register_channel(m.topic, "json", schema_ids.get(name, 0), {"kind": m.kind or ""})
            w.add_message(channels[m.topic], log_time=m.log_ns, data=text.encode(), publish_time=m.publish_ns)
            written += 1
        w.finish()
    return written


# -- replay ------------------------------------------------------------------------------------------
def rewrite(msg: RecordedMessage, old_run: str, new_run: str) -> tuple[str, bytes]:
    """The key and payload of ``msg`` on run ``new_run``: the run segment of the key and the payload's
    ``run`` field rewritten (the rest of the payload byte for byte as recorded; a payload that is not a
    msgpack map is left as it was)."""
    key = f"pamcts/{new_run}/" + msg.topic.removeprefix(f"pamcts/{old_run}/")
    try:
        obj = msgpack.unpackb(msg.data, raw=False)
    except Exception:
        return key, msg.data
    if isinstance(obj, dict) and obj.get("run") == old_run:
        obj["run"] = new_run
        return key, msgpack.packb(obj, use_bin_type=True)
    return key, msg.data


def check_speed(speed: float | None) -> float | None:
    """A replay speed factor in (0, 10000] (None: as fast as possible); ParamError naming --speed otherwise."""
    if speed is not None and not (0 < speed <= 10_000):
        raise ParamError("--speed", f"{speed!r} is outside the accepted range (0, 10000] (times the recorded pace; "
                                    "--fast: as fast as possible)")
    return speed


class Replayer:
    """Re-publishes a :class:`Recording` on run ``run``: messages on their rewritten keys, liveliness
    tokens declared and undeclared as recorded, and each node's latest recorded status answered by a
    status queryable, so that ``pamcts watch`` and ``pamcts status`` see the replayed run as a live one."""

    def __init__(self, session: Any, recording: Recording, run: str, speed: float | None = 1.0) -> None:
        check_run(run, "--run")
        self.session, self.rec, self.run, self.speed = session, recording, run, check_speed(speed)
        self.published = 0
        self._pubs: dict[str, Any] = {}
        self._tokens: dict[str, Any] = {}
        self._status: dict[str, bytes] = {}
        self._queryables: list[Any] = []

    def _publish(self, key: str, data: bytes) -> None:
        import zenoh

        pub = self._pubs.get(key)
        if pub is None:  # BLOCK: a replay loses nothing to a slow subscriber
            pub = self._pubs[key] = self.session.declare_publisher(
                key, encoding=CONTENT_TYPE, congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(data)

    def _token(self, key: str, data: bytes) -> None:
        alive = bool(msgpack.unpackb(data, raw=False).get("alive"))
        if alive and key not in self._tokens:
            self._tokens[key] = self.session.liveliness().declare_token(key)
        elif not alive and key in self._tokens:
            self._tokens.pop(key).undeclare()

    def _answer_status(self, key: str, data: bytes) -> None:
        if key not in self._status:
            def answer(query: Any, key: str = key) -> None:
                query.reply(key, self._status[key], encoding=CONTENT_TYPE)

            self._queryables.append(self.session.declare_queryable(key, answer))
        self._status[key] = data

    def serve(self, stop: threading.Event) -> dict[str, Any]:
        """Replay until the end of the recording or ``stop``; returns what was replayed."""
        msgs = self.rec.messages
        t0 = msgs[0].log_ns if msgs else 0
        start = time.monotonic()
        for m in msgs:
            if self.speed is not None:
                wait = start + (m.log_ns - t0) / 1e9 / self.speed - time.monotonic()
                if wait > 0 and stop.wait(wait):
                    break
            if stop.is_set():
                break
            key, data = rewrite(m, self.rec.run, self.run)
            if m.kind == LIVELINESS:
                self._token(key, data)
            elif m.kind == "node_status":
                self._answer_status(key, data)
            else:
                self._publish(key, data)
            self.published += 1
        return {"replayed": self.published, "of": len(msgs), "run": self.run, "from_run": self.rec.run,
                "wall_s": round(time.monotonic() - start, 3)}

    def close(self) -> None:
        for obj in [*self._pubs.values(), *self._tokens.values(), *self._queryables]:
            try:
                obj.undeclare()
            except Exception:
                pass
        self._pubs, self._tokens, self._queryables = {}, {}, []


def live_nodes(session: Any, run: str, timeout_s: float = 0.5) -> list[str]:
    """The nodes of ``run`` whose liveliness token is visible now."""
    try:
        replies = list(session.liveliness().get(keys.alive(run, "*"), timeout=timeout_s))
    except Exception:
        return []
    return sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None)
