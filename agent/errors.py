"""Which exceptions are the user's input being wrong (exit code 2 with a message) rather than bugs."""

from __future__ import annotations


class StartupError(RuntimeError):
    """A node cannot start (bad configuration, port in use, router unreachable): exit code 2."""


def is_user_error(e: BaseException) -> bool:
    """Bad parameters, a bad checkpoint, or a node that cannot start."""
    from agent.models.base import ParamError
    if isinstance(e, ParamError | StartupError):
        return True
    if type(e).__name__ == "CheckpointError":  # avoid importing torch just to ask
        from agent.policies.checkpoints import CheckpointError

        return isinstance(e, CheckpointError)
    return False
