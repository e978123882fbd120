"""The ``pamcts`` command: one thin CLI over the library (argument parsing and printing only).

Each command is one module of this package with ``add_parser(subparsers)`` and ``run(args) -> exit code``
(:data:`COMMANDS`, in the order ``--help`` lists them); :func:`main` parses the arguments (and a run config
file, :mod:`agent.cli.config`) and runs the command's ``run``. A user error (a bad value, a checkpoint that
does not fit) is printed as ``pamcts: error: ...`` with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: The command modules; ``nodes`` holds simulator, detector, agent, router, watch and inject, ``record``
#: holds record, replay and report.
COMMANDS = ("evaluate", "bench", "bounds", "select_alpha", "nodes", "status", "health", "certs", "warm", "record",
            "dashboard", "train", "reproduce", "envs", "schema", "nsgym", "demo")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command, each sub-command's ``handler`` its module's ``run`` (``argv``: the command
    line it will parse, whose ``--env`` the ``--set`` help lists the keys of)."""
    from agent.cli.common import CHOSEN_ENV, chosen_env

    CHOSEN_ENV[0] = chosen_env(list(argv or []))
    ap = argparse.ArgumentParser(prog="pamcts", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"agent.cli.{name}")
        before = set(sub.choices)
        module.add_parser(sub)
        for cmd in set(sub.choices) - before:
            sub.choices[cmd].set_defaults(handler=module.run)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run ``pamcts ARGV``; the exit code."""
    from agent.cli.config import parse_args

    try:
        # the registry loads here: a module PAMCTS_ENV_MODULES names may not import
        parser = build_parser(sys.argv[1:] if argv is None else argv)
    except ValueError as e:
        return _user_error(e)
    args = parse_args(parser, argv)
    try:
        return args.handler(args)
    except (ValueError, RuntimeError) as e:
        return _user_error(e)


def _user_error(e: Exception) -> int:
    """``pamcts: error: ...`` and exit code 2 for a user's error; anything else is raised again."""
    from agent.errors import is_user_error

    if not is_user_error(e):
        raise e
    print(f"pamcts: error: {e}", file=sys.stderr)
    return 2


__all__ = ["COMMANDS", "build_parser", "main"]
