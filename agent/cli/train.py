"""``pamcts train dqn|alphazero|sac|ppo``: a stale Q-network, an AlphaZero agent or a SAC or PPO policy on the
stationary environment."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``train`` command and its kinds (the parsers live beside the training code)."""
    from agent.experiments.train import add_train_parser
    from agent.experiments.train_alphazero import add_train_parser as add_az_parser
    from agent.experiments.train_sac import add_train_parser as add_sac_parser

    train = add_train_parser(sub)
    add_az_parser(train)
    add_sac_parser(train)


def run(args: argparse.Namespace) -> int:
    """Train the kind asked for (torch needed: exit code 2 with what to install where it is missing)."""
    import importlib.util

    from agent.errors import ParamError

    if importlib.util.find_spec("torch") is None:
        raise ParamError("train", "training needs torch, which is not installed here: pip install 'pamcts[train]' "
                                  "(inference does not: the shipped stale Qs are read from their .npz exports)")
    if args.kind == "alphazero":
        from agent.experiments.train_alphazero import run_train
    elif args.kind in ("sac", "ppo"):
        from agent.experiments.train_sac import run_train
    else:
        from agent.experiments.train import run_train
    return run_train(args)
