"""Params values <-> plain dicts (what goes on the wire and into result files), validated on the way in."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from agent.models import ENVS, ParamError, default_params


def params_to_dict(params: Any) -> dict[str, Any]:
    """The plain-data form of a params value (``to_dict`` of its dataclass)."""
    return params.to_dict()


def params_from_dict(env: str, data: dict[str, Any]) -> Any:
    """Rebuild and validate a params value of ``env``; unknown or bad fields raise naming the field."""
    if env not in ENVS:
        raise ParamError("env", f"unknown environment {env!r}; accepted: {', '.join(ENVS)}")
    if not isinstance(data, dict):
        raise ParamError("params", f"expected an object, got {type(data).__name__}")
    base = default_params(env)
    cls = type(base)
    if env == "frozenlake":
        allowed = {"map", "slip"}
        unknown = set(data) - allowed
        if unknown:
            raise ParamError(sorted(unknown)[0], f"unknown field for {env}; accepted: map, slip")
        desc = data.get("map", list(base.desc))
        slip = data.get("slip", list(base.slip))
        if not isinstance(desc, list | tuple):
            raise ParamError("map", "expected a list of row strings")
        if not isinstance(slip, list | tuple):
            raise ParamError("slip", "expected a list of 3 probabilities")
        return cls(desc=tuple(desc), slip=tuple(slip))
    names = {f.name for f in fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ParamError(sorted(unknown)[0], f"unknown field for {env}; accepted: {', '.join(sorted(names))}")
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ParamError(k, f"expected a number, got {v!r}")
    return cls(**data)
