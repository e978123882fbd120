"""``pamcts record | replay | report``: a run to an MCAP file, back onto Zenoh, and into figures.

``record`` subscribes to every key of a run and writes each message to MCAP until SIGINT / SIGTERM
or ``--seconds`` (the file is finalized either way); ``replay`` re-publishes a recording on a new
run name at its recorded pace (``--speed X``: X times faster; ``--fast``: as fast as it can);
``report`` draws the run's figures to PNG and prints a summary. Bad input exits 2 with one line.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


class _Closing:
    """What ``_serve`` closes at the end: the recorder or player, then the session."""

    def __init__(self, *things: Any) -> None:
        self.things = things

    def close(self) -> None:
        for thing in self.things:
            thing.close()


def add_parser(sub: Any) -> None:
    """The ``record``, ``replay`` and ``report`` sub-commands."""
    from agent.cli.nodes import add_zenoh_args

    rc = sub.add_parser("record", help="write every message of a run to an MCAP file (Foxglove opens it)")
    rc.add_argument("--out", required=True, metavar="FILE.mcap", help="the MCAP file to write (overwritten)")
    rc.add_argument("--seconds", type=float, help="stop after S seconds (default: until SIGINT / SIGTERM)")
    rc.add_argument("--status-every", type=float, default=1.0, metavar="S",
                    help="ask the nodes' status queryables every S seconds and record the replies (0: never)")
    add_zenoh_args(rc)

    rp = sub.add_parser("replay", help="re-publish a recorded run on a new run name (for watch, status, dashboards)")
    rp.add_argument("recording", metavar="FILE.mcap")
    pace = rp.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, default=1.0, help="X times the recorded pace (default 1)")
    pace.add_argument("--fast", action="store_true", help="as fast as possible (order kept, nothing dropped)")
    add_zenoh_args(rp)  # --run: the new run name

    rr = sub.add_parser("report", help="draw a recorded run's figures (PNG) and print a summary")
    rr.add_argument("recording", metavar="FILE.mcap")
    rr.add_argument("--out", metavar="DIR", help="folder for the PNGs (default: FILE_report/ beside the recording)")
    rr.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    rr.add_argument("--foxglove", metavar="OUT.mcap",
                    help="also write a copy with JSON message encoding (what Foxglove's plots decode)")
    rr.add_argument("--check-decisions", action="store_true",
                    help="also search every recorded state again (same seed, the recorded iterations) and count "
                         "the decisions that come out the same")
    rr.add_argument("--seed", type=int, default=0, help="with --check-decisions: the agent's --seed (default 0)")
    rr.add_argument("--checkpoint", help="with --check-decisions: the agent's --checkpoint")


def recorder_schemas() -> dict[str, dict]:
    """The JSON Schemas a recording stores: the wire schemas with params typed per environment."""
    from agent.cli.schema import registry_schemas
    from agent.nodes.recording import message_schemas

    return message_schemas(**registry_schemas())


def demo_record_kwargs(path: str | None) -> dict[str, Any]:
    """``pamcts demo``'s keyword arguments for ``--record``: the file and the schemas it stores."""
    return {} if path is None else {"record": path, "record_schemas": recorder_schemas()}


def _record(args: argparse.Namespace) -> int:
    from agent.cli.nodes import _serve, _session
    from agent.models import ParamError
    from agent.nodes.recording import Recorder

    if args.seconds is not None and not 0 < args.seconds <= 30 * 86400:
        raise ParamError("--seconds", f"{args.seconds!r} is outside the accepted range (0, 2592000]")
    schemas = recorder_schemas()
    session = _session(args)
    try:
        rec = Recorder(session, args.run, args.out, schemas=schemas, status_every_s=args.status_every)
    except BaseException:
        session.close()
        raise

    print(f"pamcts record: recording run {args.run} to {args.out} (SIGINT / SIGTERM to stop)", file=sys.stderr,
          flush=True)
    _serve(_Closing(rec, session), lambda stop: stop.wait(args.seconds))
    print(json.dumps({"recorded": rec.summary()}), flush=True)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from agent.cli.nodes import _serve, _session
    from agent.errors import StartupError
    from agent.nodes.recording import Replayer, check_speed, live_nodes, read_recording

    speed = None if args.fast else check_speed(args.speed)
    rec = read_recording(args.recording)
    session = _session(args)
    try:
        alive = live_nodes(session, args.run)
        if alive:
            raise StartupError(f"--run: run {args.run!r} has live nodes ({', '.join(alive)}); replay on a run name "
                               "nobody uses")
        player = Replayer(session, rec, args.run, speed)
    except BaseException:
        session.close()
        raise

    pace = "as fast as possible" if speed is None else f"{speed:g}x the recorded pace"
    print(f"pamcts replay: run {rec.run} from {args.recording} as run {args.run}, {pace} "
          f"({len(rec.messages)} messages)", file=sys.stderr, flush=True)
    result = _serve(_Closing(player, session), player.serve)
    print(json.dumps(result), flush=True)
    return 0


def _report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from agent.nodes.recording import read_recording
    from agent.nodes.recording_report import draw, format_summary, summarize

    rec = read_recording(args.recording)
    out = args.out or str(Path(args.recording).with_suffix("")) + "_report"
    summary = summarize(rec)
    summary["figures"] = draw(rec, out)
    if args.foxglove:
        from agent.nodes.recording import write_json_copy

        summary["foxglove"] = {"out": args.foxglove, "messages": write_json_copy(rec, args.foxglove)}
    if args.check_decisions:
        from agent.nodes.redecide import redecide

        summary["check_decisions"] = redecide(rec, seed=args.seed, checkpoint=args.checkpoint)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(format_summary(summary))
    if args.check_decisions:
        c = summary["check_decisions"]
        print(f"re-decided {c['decisions']} decisions (seed {c['seed']}): {c['same_action']} same action, "
              f"{c['same_g']} same Ḡ; first mismatches (episode, step, recorded, again): {c['mismatches']}")
    for f in summary["figures"]:
        print(f)
    if args.foxglove:
        print(f"{args.foxglove} ({summary['foxglove']['messages']} messages, JSON)")
    return 0


def run(args: argparse.Namespace) -> int:
    """Entry point of ``record``, ``replay`` and ``report``; returns the exit code."""
    import logging

    from agent.cli.nodes import _check_args, log_level
    from agent.errors import is_user_error

    logging.basicConfig(level=log_level(args), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        _check_args(args)
        return {"record": _record, "replay": _replay, "report": _report}[args.cmd](args)
    except (ValueError, RuntimeError) as e:
        if not is_user_error(e):
            raise
        print(f"pamcts {args.cmd}: error: {e}", file=sys.stderr)
        return 2
