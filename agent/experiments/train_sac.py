"""``pamcts train sac``: a stale continuous policy, Stable-Baselines3's SAC on a stationary gymnasium env.

Saved as ``PATH.npz`` (the networks as numbers, what :func:`agent.policies.sb3.load_policy` reads) and
``PATH.json`` (what made it). The shipped ``agent/checkpoints/sac_pendulum.npz`` is
``pamcts train sac --gym-env Pendulum-v1 --steps 12000 --seed 0 --out agent/checkpoints/sac_pendulum``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from agent.errors import ParamError


def add_train_parser(train: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``sac`` to the ``train`` command's kinds (``train``'s sub-parsers, found or created)."""
    acts = [a for a in train._actions if isinstance(a, argparse._SubParsersAction)]
    kinds = acts[0] if acts else train.add_subparsers(dest="kind", required=True)
    sac = kinds.add_parser("sac", help="a SAC policy (Stable-Baselines3) for a continuous action, saved as "
                                       "PATH.npz + PATH.json", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sac.add_argument("--gym-env", required=True, help="a gymnasium env id with a box action space, e.g. Pendulum-v1")
    sac.add_argument("--make", action="append", default=[], metavar="KEY=VALUE",
                     help="a keyword of gymnasium.make (repeatable; numbers are read as numbers), e.g. g=9.81")
    sac.add_argument("--steps", type=int, default=12_000, help="environment steps of training (default 12000)")
    sac.add_argument("--seed", type=int, default=0)
    sac.add_argument("--out", required=True, help="checkpoint path without suffix")
    return sac


def _make_kwargs(pairs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ParamError("make", f"{pair!r}: expected KEY=VALUE")
        try:
            out[key] = float(value) if any(c in value for c in ".eE") else int(value)
        except ValueError:
            out[key] = value
    return out


def _check_env(env_id: str, kwargs: dict[str, Any]) -> None:
    """ParamError naming ``gym_env`` (or ``make``) where the env cannot be made or its action is not a box."""
    import gymnasium as gym

    try:
        env = gym.make(env_id, **kwargs)
    except TypeError as exc:
        raise ParamError("make", f"gymnasium.make({env_id!r}) refused {sorted(kwargs)}: {exc}") from exc
    except gym.error.Error as exc:
        raise ParamError("gym_env", f"{env_id!r}: {exc}") from exc
    if not isinstance(env.action_space, gym.spaces.Box):
        raise ParamError("gym_env", f"{env_id!r} has a {type(env.action_space).__name__} action space; SAC needs a "
                                    "Box (a discrete action's stale Q: pamcts train dqn)")


def _check_out(out: str) -> None:
    """ParamError naming ``out`` where its folder cannot be made or written (before any training)."""
    folder = Path(out).parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".{Path(out).name}.write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ParamError("out", f"{out!r}: cannot write there ({exc.strerror or exc})") from exc


def run_train(args: argparse.Namespace) -> int:
    """Run ``train sac``; prints the sidecar as one JSON line. Exit 2 on a bad value."""
    from agent.policies.sb3 import train_sac

    try:
        if args.steps < 1:
            raise ParamError("steps", f"{args.steps!r} is outside the accepted range [1, inf)")
        kwargs = _make_kwargs(args.make)
        _check_env(args.gym_env, kwargs)
        _check_out(args.out)
        train_sac(args.gym_env, args.steps, args.seed, args.out, **kwargs)
    except ParamError as e:
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    with open(f"{args.out}.json") as f:
        print(json.dumps(json.load(f)))
    return 0
