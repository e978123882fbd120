"""``--config run.toml``: one run's settings for every node, the demo and the client commands.

The file (or ``PAMCTS_CONFIG`` when ``--config`` is not given) is read with :mod:`tomllib` before the
command line is parsed; its values become the defaults of the command's flags, so a flag given on
the command line overrides them (``--set`` flags are applied after the file's ``set``). Every command
takes what applies to it and leaves the rest (the simulator ignores ``[agent]``). An unknown key or a
bad value is one error naming the key, the value and what is accepted (exit 2). See
``examples/run.toml``::

    run = "lake"                 # every command
    env = "frozenlake"           # simulator, detector, agent, inject, demo
    set = { map = "4x4" }        # the problem the world starts as (simulator, detector, agent)
    seed = 0
    period_ms = 50               # the simulator's tick; the agent checks its budget against it
    budget_ms = 20               # the agent's budget (the simulator refuses one not below its period)
    log = "info"                 # debug | info | warning (-v / -q)
    [zenoh]                      # mode, connect, listen, config (a Zenoh JSON5 file)
    [simulator]                  # mode, episodes, wait_for_agent, rt_priority, drift = ["p=-0.01"], drift_persist,
                                 # nsgym = "lake", nsgym_level
    [detector]                   # detect, sigma = { p = 0.05 }, rt_priority, drift_half_life, drift_episodes
    [agent]                      # alpha, checkpoint, preset, iteration_cap, rt_priority
    [sweep]                      # enabled, racing, score, resweep_s, resweep_move (the agent's α sweep)
    [demo]                       # duration, topology
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from typing import Any

from agent.errors import ConfigError

_NODES = ("simulator", "detector", "agent")
_ZENOH = (*_NODES, "watch", "inject", "status", "record", "replay", "dashboard")
_LEVELS = ("debug", "info", "warning")

#: key -> (kind of value, {command: argparse dest}); kinds: str, int, number, bool, strs, sets, sigma, level.
KEYS: dict[str, tuple[str, dict[str, str]]] = {
    "run": ("str", {c: "run" for c in (*_ZENOH, "demo") if c != "replay"}),  # replay's --run is the new name
    "env": ("str", {c: "env" for c in (*_NODES, "inject", "demo")}),
    "set": ("sets", {c: "set" for c in _NODES}),
    "seed": ("int", {c: "seed" for c in (*_NODES, "demo")}),
    "period_ms": ("number", {"simulator": "period_ms", "agent": "period_ms", "demo": "period_ms"}),
    "budget_ms": ("number", {"agent": "budget_ms", "simulator": "agent_budget_ms", "demo": "budget_ms"}),
    "state_dir": ("str", {"simulator": "state_dir", "agent": "state_dir"}),
    "log": ("level", {c: "log" for c in _ZENOH}),
    "zenoh.mode": ("str", {c: "mode" for c in _ZENOH}),
    "zenoh.connect": ("strs", {c: "connect" for c in _ZENOH}),
    "zenoh.listen": ("strs", {c: "listen" for c in _ZENOH}),
    "zenoh.config": ("str", {c: "zenoh_config" for c in _ZENOH}),
    "simulator.mode": ("str", {"simulator": "sim_mode"}),
    "simulator.episodes": ("int", {"simulator": "episodes"}),
    "simulator.wait_for_agent": ("number", {"simulator": "wait_for_agent"}),
    "simulator.rt_priority": ("int", {"simulator": "rt_priority"}),
    "simulator.drift": ("strs", {"simulator": "drift", "demo": "drift"}),
    "simulator.drift_persist": ("bool", {"simulator": "drift_persist"}),
    "simulator.nsgym": ("str", {"simulator": "nsgym", "demo": "nsgym"}),
    "simulator.nsgym_level": ("str", {"simulator": "nsgym_level"}),
    "detector.detect": ("str", {"detector": "detect_mode"}),
    "detector.sigma": ("sigma", {"detector": "sigma"}),
    "detector.rt_priority": ("int", {"detector": "rt_priority"}),
    "detector.drift_half_life": ("number", {"detector": "drift_half_life"}),
    "detector.drift_episodes": ("str", {"detector": "drift_episodes"}),
    "agent.alpha": ("alpha", {"agent": "alpha"}),
    "agent.checkpoint": ("str", {"agent": "checkpoint"}),
    "agent.preset": ("str", {"agent": "preset"}),
    "agent.iteration_cap": ("int", {"agent": "iteration_cap"}),
    "agent.rt_priority": ("int", {"agent": "rt_priority"}),
    "sweep.enabled": ("bool", {"agent": "no_sweep"}),
    "sweep.racing": ("number", {"agent": "sweep_racing"}),
    "sweep.score": ("str", {"agent": "sweep_score"}),
    "sweep.resweep_s": ("number", {"agent": "resweep_s"}),
    "sweep.resweep_move": ("number", {"agent": "resweep_move"}),
    "demo.duration": ("number", {"demo": "duration"}),
    "demo.topology": ("str", {"demo": "topology"}),
}
_TABLES = sorted({k.split(".")[0] for k in KEYS if "." in k})
_ACCEPTED = {"str": "a string", "int": "an integer", "number": "a number", "bool": "true or false",
             "alpha": "a number in [0, 1] or \"auto\"",
             "strs": "a string or a list of strings", "sets": "a table KEY = VALUE (or a list of \"KEY=VALUE\")",
             "sigma": "a table KEY = σ (numbers ≥ 0)", "level": "one of " + ", ".join(_LEVELS)}


def _fmt(v: Any) -> str:
    return repr(v) if not isinstance(v, bool) else str(v).lower()


def _check(key: str, kind: str, v: Any, choices: Any) -> Any:
    """The value of ``key`` as the flag's parsed value would be; ConfigError when it is not acceptable."""
    def bad(accepted: str) -> ConfigError:
        return ConfigError(f"{key} = {_fmt(v)}; accepted: {accepted}")

    number = isinstance(v, int | float) and not isinstance(v, bool)
    if kind in ("str", "level") and not isinstance(v, str) or kind == "int" and (isinstance(v, bool) or not
                                                                               isinstance(v, int)):
        raise bad(_ACCEPTED[kind])
    if kind == "number" and not (number and math.isfinite(v)) or kind == "bool" and not isinstance(v, bool):
        raise bad(_ACCEPTED[kind])
    if kind == "alpha":
        if v == "auto":
            return v
        if not (number and 0.0 <= v <= 1.0):
            raise bad(_ACCEPTED[kind])
        return float(v)
    if kind == "number":
        v = float(v)
    if kind == "level" and v not in _LEVELS:
        raise bad(_ACCEPTED[kind])
    if kind == "strs":
        items = [v] if isinstance(v, str) else v
        if not isinstance(items, list) or not items or not all(isinstance(x, str) for x in items):
            raise bad(_ACCEPTED[kind])
        return items
    if kind == "sets":
        if isinstance(v, list) and all(isinstance(x, str) and "=" in x for x in v):
            return list(v)
        if not isinstance(v, dict):
            raise bad(_ACCEPTED[kind])
        out = []
        for k, x in v.items():
            if isinstance(x, list) and x and all(isinstance(y, int | float) and not isinstance(y, bool) for y in x):
                x = ",".join(str(y) for y in x)  # slip = [0.8, 0.1, 0.1] -> slip=0.8,0.1,0.1
            elif isinstance(x, bool) or not isinstance(x, str | int | float):
                raise ConfigError(f"{key}.{k} = {_fmt(x)}; accepted: a string, a number or a list of numbers")
            out.append(f"{k}={x}")
        return out
    if kind == "sigma":
        if not isinstance(v, dict):
            raise bad(_ACCEPTED[kind])
        for k, x in v.items():
            if isinstance(x, bool) or not isinstance(x, int | float) or not x >= 0 or not math.isfinite(x):
                raise ConfigError(f"{key}.{k} = {_fmt(x)}; accepted: a number ≥ 0")
        return [f"{k}={x}" for k, x in v.items()]
    if choices is not None and v not in choices:
        raise bad("one of " + ", ".join(map(str, choices)))
    return v


def load(path: str, choices: dict[str, Any] | None = None) -> dict[str, Any]:
    """The validated, flattened config (``{"zenoh.mode": "client", …}``); ConfigError when it is bad.

    ``choices``: key -> the values its flag accepts (from the parser: environments, modes, scores).
    """
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"cannot read it: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"not valid TOML: {e}") from None
    flat: dict[str, Any] = {}
    for k, v in data.items():
        if k in _TABLES:
            if not isinstance(v, dict):
                raise ConfigError(f"{k} = {_fmt(v)}; accepted: a table [{k}]")
            flat.update({f"{k}.{sk}": sv for sk, sv in v.items()})
        else:
            flat[k] = v
    out = {}
    for k, v in flat.items():
        if k not in KEYS:
            table = k.split(".")[0] if "." in k else None
            keys = [x for x in KEYS if (x.split(".")[0] == table if table else "." not in x)]
            where = f"[{table}] keys" if table else f"top-level keys {', '.join(keys)} and the tables"
            names = ", ".join(x.split(".", 1)[1] for x in keys) if table else ", ".join(f"[{t}]" for t in _TABLES)
            raise ConfigError(f"unknown key {k!r}; accepted {where}: {names}")
        out[k] = _check(k, KEYS[k][0], v, (choices or {}).get(k))
    return out


def _config_path(argv: list[str]) -> str | None:
    for i, a in enumerate(argv):
        name, eq, value = a.partition("=")
        if len(name) >= 6 and "--config".startswith(name):  # argparse's abbreviations: --conf, --confi
            if eq:
                return value
            return argv[i + 1] if i + 1 < len(argv) else None
    return os.environ.get("PAMCTS_CONFIG") or None


def parse_args(ap: argparse.ArgumentParser, argv: list[str] | None = None) -> argparse.Namespace:
    """``ap.parse_args(argv)`` with the config file's values as the defaults of the command's flags."""
    argv = list(sys.argv[1:] if argv is None else argv)
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    cmd = next((a for a in argv if a in sub.choices), None)
    path = _config_path(argv)
    if path is None or cmd is None or not any(cmd in dests for _, dests in KEYS.values()):
        return ap.parse_args(argv)
    sp = sub.choices[cmd]
    actions = {a.dest: a for a in sp._actions}
    choices = {k: actions[d[cmd]].choices for k, (_, d) in KEYS.items() if cmd in d and d[cmd] in actions}
    for k, (_, d) in KEYS.items():  # a key this command does not take is still checked against any flag's choices
        if k not in choices:
            dest = next(iter(d.items()))
            other = next((a for a in sub.choices[dest[0]]._actions if a.dest == dest[1]), None) \
                if dest[0] in sub.choices else None
            choices[k] = getattr(other, "choices", None)
    try:
        values = load(path, choices)
    except ConfigError as e:
        print(f"pamcts {cmd}: error: config {path}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    later: dict[str, Any] = {}
    for k, v in values.items():
        dest = KEYS[k][1].get(cmd)
        if dest == "log":
            sp.set_defaults(verbose=v == "debug", quiet=v == "warning")
            continue
        if dest is None or dest not in actions:
            continue
        a = actions[dest]
        if dest == "no_sweep":
            v = not v
        if isinstance(a, argparse._AppendAction):
            later[dest] = v
        else:
            a.default = v
        a.required = False
    args = ap.parse_args(argv)
    for dest, v in later.items():
        given = getattr(args, dest, None)
        if dest in ("set", "sigma"):
            setattr(args, dest, [*v, *(given or [])])  # the flags' keys come last: they win
        elif not given:
            setattr(args, dest, v)
    return args
