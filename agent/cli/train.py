"""``pamcts train dqn|alphazero``: a stale Q-network or an AlphaZero agent on the stationary environment."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``train`` command and its kinds (the parsers live beside the training code)."""
    from agent.experiments.train import add_train_parser
    from agent.experiments.train_alphazero import add_train_parser as add_az_parser

    train = add_train_parser(sub)
    add_az_parser(train)


def run(args: argparse.Namespace) -> int:
    """Train the kind asked for."""
    if args.kind == "alphazero":
        from agent.experiments.train_alphazero import run_train
    else:
        from agent.experiments.train import run_train
    return run_train(args)
