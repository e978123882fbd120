"""``pamcts schema``: the wire schemas with ``params`` typed per environment from the registry.

The wire contract (:mod:`schemas`) knows no environment, so the per-environment params schemas are
built here, from each registered spec's default params: a JSON Schema of its ``to_dict()`` fields
(the keys the nodes publish are required; a dataclass field that ``to_dict`` leaves out when it has
its default, and that the spec accepts back, is optional). Ranges are the spec's own business: the
nodes check them when decoding; the schema gives the types, the keys and fixed lengths.
"""

from __future__ import annotations

import dataclasses
from typing import Any


def _value_schema(v: Any) -> dict[str, Any]:
    if isinstance(v, bool):
        return {"type": "boolean"}
    if isinstance(v, int):
        return {"type": "integer"}
    if isinstance(v, float):
        return {"type": "number"}
    if isinstance(v, str):
        return {"type": "string"}
    if isinstance(v, list | tuple):
        if v and all(isinstance(x, str) for x in v):  # e.g. a map's rows: any number of them
            return {"type": "array", "items": {"type": "string"}, "minItems": 1}
        if all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):  # a vector: its length is fixed
            return {"type": "array", "items": {"type": "number"}, "minItems": len(v), "maxItems": len(v)}
        return {"type": "array"}
    if isinstance(v, dict):
        return {"type": "object"}
    return {}


def params_schema(spec: Any) -> dict[str, Any]:
    """The JSON Schema of ``spec``'s params in their ``to_dict()`` (wire) form."""
    default = spec.default_params()
    data = default.to_dict()
    props = {k: _value_schema(v) for k, v in data.items()}
    if dataclasses.is_dataclass(default):
        for f in dataclasses.fields(default):
            if f.name in props:
                continue
            value = getattr(default, f.name)
            try:
                spec.params_from_dict({**data, f.name: value})
            except (ValueError, TypeError):
                continue  # not a wire key (e.g. FrozenLake's desc travels as "map")
            props[f.name] = _value_schema(value)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"{spec.name} params",
        "description": f"{spec.summary} — the params of {spec.name} as they travel on the wire "
                       f"(to_dict() of {type(default).__name__}); default: {data}",
        "type": "object",
        "properties": props,
        "required": list(data),
        "additionalProperties": False,
    }


def registry_schemas() -> dict[str, Any]:
    """``write_json_schemas`` keyword arguments from the environment registry."""
    from agent.envs import specs

    params, changes = {}, {}
    for spec in specs():
        params[spec.name] = params_schema(spec)
        changes[spec.name] = [k for k in spec.set_keys if k not in spec.fixed_keys]
    return {"params": params, "change_keys": changes}


def add_parser(sub: Any) -> None:
    """The ``schema`` command."""
    sc = sub.add_parser("schema", help="write the JSON Schema of every wire message")
    sc.add_argument("--out", default="schemas/json", help="output directory (default: schemas/json)")


def run(args: Any) -> int:
    """Write the schemas; print their paths."""
    from schemas import write_json_schemas

    for path in write_json_schemas(args.out, **registry_schemas()):
        print(path)
    return 0
