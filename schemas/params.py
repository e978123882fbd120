"""Params on the wire: plain dicts, checked against their environment by a validator the nodes install.

The wire contract knows no environment: a message carries an environment name and a params dict of
JSON values. What the values must be is the environment's own business, so the process that decodes
messages installs a :class:`ParamsValidator` (the nodes install the environment registry's, see
:mod:`agent.nodes.runtime`). A message whose params the validator refuses is invalid, naming the field.
"""

from __future__ import annotations

from typing import Any, Protocol


class ParamsValidator(Protocol):
    """Checks the params of an environment; raises ``ValueError`` naming the field and the range."""

    def check_env(self, env: str) -> None:
        """An environment name."""

    def check_params(self, env: str, params: dict[str, Any]) -> None:
        """A params dict (``to_dict()`` form) of ``env``."""

    def check_sets(self, env: str, sets: dict[str, str]) -> None:
        """``--set``-style strings of a change to ``env``."""


_VALIDATOR: ParamsValidator | None = None


def install_validator(validator: ParamsValidator | None) -> None:
    """Use ``validator`` for every message decoded in this process from now on (None: structure only)."""
    global _VALIDATOR
    _VALIDATOR = validator


def check_env(env: str) -> str:
    if _VALIDATOR is not None:
        _VALIDATOR.check_env(env)
    return env


def check_params(env: str, params: dict[str, Any]) -> None:
    if _VALIDATOR is not None:
        _VALIDATOR.check_params(env, params)


def check_sets(env: str, sets: dict[str, str]) -> None:
    if _VALIDATOR is not None:
        _VALIDATOR.check_sets(env, sets)


def params_to_dict(params: Any) -> dict[str, Any]:
    """The plain-data form of a params value (``to_dict`` of its dataclass)."""
    return params.to_dict()
