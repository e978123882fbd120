"""Every exception that means the user's input is wrong (exit code 2 with a message) rather than a bug, defined
in one place; the modules that raise them import them from here (``agent.models.ParamError`` and the other
old names stay as aliases). The wire contract keeps its own ``schemas.wire.WireError``: it imports nothing of
``agent``."""

from __future__ import annotations

from pathlib import Path


class ParamError(ValueError):
    """A parameter value is invalid. ``field`` names it, the message gives the accepted range."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        """Pickles with both arguments, so an error raised in a worker process reaches the parent intact."""
        return (type(self), (self.field, self.message))


class MissingDependency(ParamError):
    """An environment or command needs an optional package that is not installed; the message says which extra
    installs it."""

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (self.field, self.message))


class CheckpointError(ValueError):
    """A checkpoint cannot be used. The message names the file and what is wrong with it."""

    def __init__(self, path: Path | str, problem: str) -> None:
        super().__init__(f"checkpoint {path}: {problem}")
        self.path = Path(path)
        self.problem = problem


class ConfigError(ValueError):
    """A bad config file: the message names the file, the key, the value and what is accepted."""


class StartupError(RuntimeError):
    """A node cannot start (bad configuration, port in use, router unreachable): exit code 2."""


class SpecCheckError(ValueError):
    """What :func:`agent.envs.check_spec` found wrong with a spec: ``name`` and one line per ``problems``."""

    def __init__(self, name: str, problems: list[str]) -> None:
        self.name = name
        self.problems = list(problems)
        super().__init__(f"{name}: " + "; ".join(self.problems))


def is_user_error(e: BaseException) -> bool:
    """Bad parameters, a bad checkpoint, or a node that cannot start."""
    return isinstance(e, ParamError | StartupError | CheckpointError)


__all__ = ["CheckpointError", "ConfigError", "MissingDependency", "ParamError", "SpecCheckError", "StartupError",
           "is_user_error"]
