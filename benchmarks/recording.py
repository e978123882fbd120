"""Recorder and replay throughput: how many messages per second ``pamcts record`` writes and ``pamcts
replay --fast`` re-publishes, and the bytes a message takes in the file.

One peer listens on a free 127.0.0.1 port and publishes ``--messages`` ``State`` messages (BLOCK
congestion control, as the nodes publish) as fast as it can; a second peer records them
(:class:`~agent.nodes.recording.Recorder`, the code of ``pamcts record``). Then the file is read
back (:func:`~agent.nodes.recording.read_recording`) and replayed as fast as possible on another run
name to a counting subscriber. Each phase is timed from its first message to the last one seen.
Writes ``OUT`` (default ``results/recording_bench.json``).

Run from the repository root::

    .venv/bin/python benchmarks/recording.py --messages 20000
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import threading
import time

from agent.nodes.harness import free_port
from agent.nodes.recording import Recorder, Replayer, read_recording
from agent.nodes.runtime import open_session, zenoh_config
from schemas import keys
from schemas.messages import State
from schemas.wire import encode


def _wait(pred, timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while not pred() and time.monotonic() < end:
        time.sleep(0.005)


def main() -> None:
    import zenoh

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20_000)
    ap.add_argument("--out", default="results/recording_bench.json")
    args = ap.parse_args()
    ep = f"tcp/127.0.0.1:{free_port()}"
    pub = open_session(zenoh_config("peer", None, [ep]))
    rec_session = open_session(zenoh_config("peer", [ep], None))
    path = os.path.join(tempfile.mkdtemp(), "bench.mcap")
    try:
        rec = Recorder(rec_session, "bench", path, status_every_s=0)
        time.sleep(0.5)
        p = pub.declare_publisher(keys.state("bench"), congestion_control=zenoh.CongestionControl.BLOCK)
        payloads = [encode(State(run="bench", episode=0, step=i % 1000, env="cartpole",
                                 observation=[0.01, -0.02, 0.03, 0.04], reward=1.0, terminated=False,
                                 truncated=False, wall_time=time.time())) for i in range(args.messages)]
        t0 = time.perf_counter()
        for data in payloads:
            p.put(data)
        _wait(lambda: sum(rec.counts.values()) >= args.messages)
        record_s = time.perf_counter() - t0
        recorded = rec.close()["messages"]
        t0 = time.perf_counter()
        recording = read_recording(path)
        read_s = time.perf_counter() - t0
        seen = [0]
        rec_session.declare_subscriber(keys.state("bench2"), lambda s: seen.__setitem__(0, seen[0] + 1))
        time.sleep(0.5)
        player = Replayer(pub, recording, "bench2", speed=None)
        t0 = time.perf_counter()
        player.serve(threading.Event())
        _wait(lambda: seen[0] >= len(recording.messages))
        replay_s = time.perf_counter() - t0
        player.close()
    finally:
        rec_session.close()
        pub.close()
    out = {
        "messages": args.messages, "recorded": recorded, "replayed_seen": seen[0],
        "record_msgs_per_s": round(recorded / record_s), "read_msgs_per_s": round(len(recording.messages) / read_s),
        "replay_msgs_per_s": round(seen[0] / replay_s), "file_bytes": os.path.getsize(path),
        "bytes_per_message": round(os.path.getsize(path) / recorded, 1), "payload_bytes": len(payloads[0]),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "command": f"python benchmarks/recording.py --messages {args.messages}",
    }
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
