"""``pamcts train sac`` / ``pamcts train ppo``: a stale continuous policy, Stable-Baselines3's SAC or PPO (under
``VecNormalize`` unless ``--no-normalize``) on a stationary gymnasium env.

Saved as ``PATH.npz`` (the networks as numbers, what :func:`agent.policies.sb3.load_policy` reads) and
``PATH.json`` (what made it). The shipped ``agent/checkpoints/sac_pendulum.npz`` is
``pamcts train sac --gym-env Pendulum-v1 --steps 12000 --seed 0 --out agent/checkpoints/sac_pendulum``; the shipped
``agent/checkpoints/sac_mountaincar_continuous.npz`` (the temporally correlated Ornstein-Uhlenbeck action noise is what
finds the goal: without it, SAC at these settings or at SB3's defaults never reached it in 16000-24000 steps) is::

    pamcts train sac --gym-env MountainCarContinuous-v0 --steps 16000 --seed 0 \\
        --sac 'action_noise={"kind": "ou", "sigma": 0.5}' --sac ent_coef=0.1 --sac train_freq=32 \\
        --sac gradient_steps=32 --sac batch_size=256 --out agent/checkpoints/sac_mountaincar_continuous
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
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
    sac.add_argument("--sac", action="append", default=[], metavar="KEY=VALUE",
                     help="a keyword of Stable-Baselines3's SAC (repeatable; VALUE read as JSON where it is, else "
                          "as --make reads it), e.g. ent_coef=0.1 or action_noise='{\"kind\": \"ou\", \"sigma\": 0.5}'")
    sac.add_argument("--steps", type=int, default=12_000, help="environment steps of training (default 12000)")
    sac.add_argument("--seed", type=int, default=0)
    sac.add_argument("--out", required=True, help="checkpoint path without suffix")
    _add_ppo_parser(kinds)
    return sac


def _value(text: str) -> Any:
    """``--make``'s reading of a value: a number where it is one (a float where it has ``.``, ``e`` or ``E``)."""
    try:
        return float(text) if any(c in text for c in ".eE") else int(text)
    except ValueError:
        return text


def _add_ppo_parser(kinds: Any) -> None:
    """``train ppo``: the same env, keywords, seed and output as ``train sac``, and ``--no-normalize``."""
    ppo = kinds.add_parser("ppo", help="a PPO policy (Stable-Baselines3) for a continuous action, its VecNormalize "
                                       "statistics and value head exported with it, saved as PATH.npz + PATH.json")
    ppo.add_argument("--gym-env", required=True, help="a gymnasium env id with a box action space, e.g. Pendulum-v1")
    ppo.add_argument("--make", action="append", default=[], metavar="KEY=VALUE",
                     help="a keyword of gymnasium.make (repeatable; numbers are read as numbers)")
    ppo.add_argument("--steps", type=int, default=50_000, help="environment steps of training (default 50000)")
    ppo.add_argument("--seed", type=int, default=0)
    ppo.add_argument("--no-normalize", action="store_true", help="train without VecNormalize")
    ppo.add_argument("--out", required=True, help="checkpoint path without suffix")


def _make_kwargs(pairs: list[str], field: str = "make", parse: Callable[[str], Any] = _value) -> dict[str, Any]:
    """``KEY=VALUE`` pairs as keywords, each value read by ``parse``; ParamError naming ``field`` on a bad pair."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ParamError(field, f"{pair!r}: expected KEY=VALUE")
        out[key] = parse(value)
    return out


def _json_value(text: str) -> Any:
    """``--sac``'s reading of a value: JSON where it parses (``true``, ``[1, "episode"]``, ``{...}``), else
    :func:`_value`'s."""
    try:
        return json.loads(text)
    except ValueError:
        return _value(text)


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
        raise ParamError("gym_env", f"{env_id!r} has a {type(env.action_space).__name__} action space; SAC and PPO "
                                    "need a Box here (a discrete action's stale Q: pamcts train dqn)")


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
    """Run ``train sac`` or ``train ppo``; prints the sidecar as one JSON line. Exit 2 on a bad value."""
    from agent.policies.ppo import train_ppo
    from agent.policies.sb3 import check_sac_kwargs, train_sac

    try:
        if args.steps < 1:
            raise ParamError("steps", f"{args.steps!r} is outside the accepted range [1, inf)")
        kwargs = _make_kwargs(args.make)
        sac_kwargs = _make_kwargs(args.sac, "sac", _json_value) if args.kind == "sac" else {}
        check_sac_kwargs(sac_kwargs)
        _check_env(args.gym_env, kwargs)
        _check_out(args.out)
        if args.kind == "ppo":
            train_ppo(args.gym_env, args.steps, args.seed, args.out, normalize=not args.no_normalize, **kwargs)
        else:
            train_sac(args.gym_env, args.steps, args.seed, args.out, sac_kwargs=sac_kwargs, **kwargs)
    except ParamError as e:
        print(f"pamcts: error: {e}", file=sys.stderr)
        return 2
    with open(f"{args.out}.json") as f:
        print(json.dumps(json.load(f)))
    return 0
