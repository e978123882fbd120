"""msgpack encoding with size limits, and decoding errors that say what went wrong.

``decode`` raises :class:`WireError` whose ``reason`` tells the failure apart, so a node can count
rejected messages per reason: ``oversized``, ``empty``, ``decode`` (not msgpack / truncated),
``not-a-map``, ``schema-version``, ``wrong-kind``, ``validation``.
"""

from __future__ import annotations

from typing import TypeVar

import msgpack
from pydantic import ValidationError

from schemas.messages import SCHEMA_VERSION, Message

#: Largest payload a node accepts (bytes). Our biggest message (a Decision) is well under 2 KiB.
MAX_PAYLOAD = 64 * 1024
CONTENT_TYPE = "application/msgpack"

M = TypeVar("M", bound=Message)


class WireError(ValueError):
    """A payload that cannot become a message; ``reason`` is a short machine-readable tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def encode(msg: Message) -> bytes:
    """The msgpack bytes of ``msg`` (refuses to produce a payload peers would reject as oversized)."""
    data = msgpack.packb(msg.model_dump(mode="json"), use_bin_type=True)
    if len(data) > MAX_PAYLOAD:
        raise WireError("oversized", f"{len(data)} bytes > {MAX_PAYLOAD}")
    return data


def decode(cls: type[M], payload: bytes, max_bytes: int = MAX_PAYLOAD) -> M:
    """Decode and validate one message of type ``cls``."""
    if len(payload) > max_bytes:
        raise WireError("oversized", f"{len(payload)} bytes > {max_bytes}")
    if not payload:
        raise WireError("empty", "empty payload")
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True, max_str_len=max_bytes,
                              max_bin_len=max_bytes, max_array_len=4096, max_map_len=256, max_ext_len=0)
    except Exception as e:  # msgpack raises several types: ExtraData, FormatError, ValueError, ...
        raise WireError("decode", f"{type(e).__name__}: {e}") from None
    if not isinstance(obj, dict):
        raise WireError("not-a-map", f"expected a map, got {type(obj).__name__}")
    version = obj.get("schema_version")
    if version != SCHEMA_VERSION:
        raise WireError("schema-version", f"schema_version {version!r}; this node speaks {SCHEMA_VERSION}")
    kind = cls.model_fields["kind"].default
    if obj.get("kind") != kind:
        raise WireError("wrong-kind", f"kind {obj.get('kind')!r}, expected {kind!r}")
    try:
        return cls.model_validate(obj)
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        raise WireError("validation", f"{where}: {first['msg']}") from None
