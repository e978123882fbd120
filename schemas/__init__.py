"""The wire contract shared by every node: messages, msgpack with limits, key expressions, params."""

from collections.abc import Mapping, Sequence
from typing import Any

from schemas import keys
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
from schemas.wire import CONTENT_TYPE, MAX_PAYLOAD, WireError, decode, encode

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


#: The Zenoh key expression of each message (``{run}``: the run name; ``{node}``: simulator, detector or agent).
KEY_EXPRS = {
    "state": keys.state("{run}"),
    "true_params": keys.true_params("{run}"),
    "param_estimate": keys.estimate("{run}"),
    "decision": keys.decision("{run}"),
    "change": keys.change("{run}"),
    "alpha_selected": keys.alpha("{run}"),
    "node_status": keys.status("{run}", "{node}"),
}
_HOW = {
    "change": "put by `pamcts inject` (or any peer) on",
    "node_status": "the reply of each node's status queryable (a Zenoh get) on",
    "param_estimate": "published on (and the detector's latest-value queryable answers on)",
}


def json_schema(kind: str, params: Mapping[str, dict] | None = None,
                change_keys: Mapping[str, Sequence[str]] | None = None) -> dict[str, Any]:
    """The JSON Schema of message ``kind``, with its encoding and key expression stated in it.

    ``params``: environment name -> JSON Schema of its params (the registry's; the wire contract knows
    no environment): ``env`` is then one of them and ``params`` is checked against the schema of the
    message's ``env``. ``change_keys``: environment name -> the keys a change may set.
    """
    cls = MESSAGES[kind]
    schema: dict[str, Any] = {"$schema": "https://json-schema.org/draft/2020-12/schema", **cls.model_json_schema()}
    key = KEY_EXPRS[kind]
    schema["x-pamcts-key"] = key
    schema["x-pamcts-encoding"] = CONTENT_TYPE
    schema["$comment"] = (f"Wire encoding: one msgpack map of these fields ({CONTENT_TYPE}, at most {MAX_PAYLOAD} "
                          f"bytes), {_HOW.get(kind, 'published on')} the Zenoh key expression {key}; "
                          f"schema_version {SCHEMA_VERSION}.")
    props = schema["properties"]
    if params:
        defs = schema.setdefault("$defs", {})
        refs = {}
        for env, sub in params.items():
            defs[f"params.{env}"] = {k: v for k, v in sub.items() if k != "$schema"}
            refs[env] = {"$ref": f"#/$defs/params.{env}"}
        if "env" in props:
            props["env"] = {**props["env"], "enum": sorted(params)}
        if "params" in props and "env" in props:
            schema["allOf"] = [{"if": {"properties": {"env": {"const": env}}, "required": ["env"]},
                                "then": {"properties": {"params": ref}}} for env, ref in refs.items()]
        elif "params" in props:  # no env field (NodeStatus): the params of one of the environments, or null
            props["params"] = {"description": props["params"].get("description", ""), "default": None,
                               "anyOf": [*refs.values(), {"type": "null"}]}
    if change_keys and kind == "change":
        schema["allOf"] = [{"if": {"properties": {"env": {"const": env}}, "required": ["env"]},
                            "then": {"properties": {"set": {"propertyNames": {"enum": list(ks)}}}}}
                           for env, ks in change_keys.items()]
    return schema


def write_json_schemas(out_dir: str, params: Mapping[str, dict] | None = None,
                       change_keys: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Write ``<kind>.schema.json`` for every message into ``out_dir`` (and ``params.<env>.schema.json``
    for every environment of ``params``); returns the paths. See :func:`json_schema`."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind in MESSAGES:
        p = out / f"{kind}.schema.json"
        p.write_text(json.dumps(json_schema(kind, params, change_keys), indent=2, ensure_ascii=False) + "\n")
        paths.append(str(p))
    for env, sub in (params or {}).items():
        p = out / f"params.{env}.schema.json"
        p.write_text(json.dumps(sub, indent=2, ensure_ascii=False) + "\n")
        paths.append(str(p))
    return paths
