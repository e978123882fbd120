"""The wire contract shared by every node: messages, msgpack with limits, key expressions, params."""

from schemas.messages import (
    MESSAGES,
    SCHEMA_VERSION,
    AlphaSelected,
    ChangeCommand,
    Decision,
    Message,
    NodeStatus,
    ParamEstimate,
    State,
    TrueParams,
)
from schemas.params import ParamsValidator, install_validator, params_to_dict
from schemas.wire import MAX_PAYLOAD, WireError, decode, encode

__all__ = [
    "MAX_PAYLOAD",
    "MESSAGES",
    "SCHEMA_VERSION",
    "AlphaSelected",
    "ChangeCommand",
    "Decision",
    "Message",
    "NodeStatus",
    "ParamEstimate",
    "State",
    "TrueParams",
    "WireError",
    "decode",
    "encode",
    "ParamsValidator",
    "install_validator",
    "params_to_dict",
]


def write_json_schemas(out_dir: str) -> list[str]:
    """Write ``<kind>.schema.json`` for every message into ``out_dir``; returns the paths."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind, cls in MESSAGES.items():
        p = out / f"{kind}.schema.json"
        p.write_text(json.dumps(cls.model_json_schema(), indent=2) + "\n")
        paths.append(str(p))
    return paths
