"""What a node keeps across a restart: one JSON file per node and run in a state directory.

The simulator keeps the params in force, their version and the last operator change it took (``--state-dir``);
the agent keeps the α chosen per params, so a restarted agent does not sweep again for params it has seen. A
file is replaced atomically (written beside it, then renamed), and fsynced where the caller asks, so a node
killed while writing leaves the previous file whole. A file that cannot be read is moved aside (``.corrupt``)
with a warning, and the node starts from its flags.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from agent.models import ParamError

log = logging.getLogger("pamcts.persist")


class StateFile:
    """``DIR/<node>-<run>.json``: what node ``node`` of run ``run`` keeps across restarts."""

    def __init__(self, directory: str | os.PathLike, node: str, run: str) -> None:
        d = Path(directory)
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ParamError("state_dir", f"{str(d)!r} cannot be made a directory: {e.strerror or e}") from None
        if not os.access(d, os.W_OK):
            raise ParamError("state_dir", f"{str(d)!r} is not writable")
        self.path = d / f"{node}-{run}.json"

    def load(self) -> dict[str, Any] | None:
        """The mapping kept, or None where there is none (or it could not be read: moved aside, warned)."""
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return None
        try:
            data = json.loads(text)
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
        except ValueError as e:
            aside = self.path.with_suffix(".json.corrupt")
            os.replace(self.path, aside)
            log.warning("persist: %s could not be read (%s): moved to %s; starting from the flags", self.path, e, aside)
            return None
        return data

    def save(self, data: dict[str, Any], durable: bool = True) -> None:
        """Replace the kept mapping by ``data``; ``durable``: on disk before this returns (fsync)."""
        tmp = self.path.with_suffix(".json.tmp")
        with open(tmp, "w") as f:
            json.dump(data, f, sort_keys=True)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, self.path)


__all__ = ["StateFile"]
