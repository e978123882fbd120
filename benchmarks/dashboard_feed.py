"""Does a dashboard slow a publishing node? Publish rate and put() times with and without one listening.

Run: ``.venv/bin/python benchmarks/dashboard_feed.py [--messages 20000] [--paced 3000] [--repeats 3]``.
One session listens and publishes ``Decision`` messages with congestion control BLOCK (as the nodes
do): a burst as fast as it can, then, once the subscriber caught up, more at 1 kHz. Meanwhile, in
another process, there is no subscriber (``none``), ``pamcts dashboard`` with its page polled once a
second (``dashboard``), or a subscriber that decodes and aggregates inside its Zenoh callback
(``decode-in-callback``, what the dashboard avoids). Prints one JSON line per run and writes the
medians to ``results/dashboard_feed.json``.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import zenoh

from agent.nodes.harness import free_port, stop_children
from agent.nodes.runtime import open_session, zenoh_config
from schemas import keys
from schemas.messages import Decision
from schemas.wire import CONTENT_TYPE, encode

ROOT = Path(__file__).resolve().parents[1]
# a subscriber doing the dashboard's work (decode, validate, aggregate) in its callback
DECODING = """
import sys, time
from agent.nodes.dashboard import RunView
from agent.nodes.runtime import open_session, zenoh_config
from schemas.messages import Decision
from schemas.wire import decode
view = RunView()
s = open_session(zenoh_config("peer", [sys.argv[1]], None))
sub = s.declare_subscriber(sys.argv[2], lambda x: view.on_decision(decode(Decision, x.payload.to_bytes()), time.time()))
print("ready", flush=True)
sys.stdin.read()
s.close()
"""


def _subscriber(mode: str, ep: str, run: str) -> tuple[subprocess.Popen | None, str | None]:
    if mode == "none":
        return None, None
    cmd = ([sys.executable, "-m", "agent.cli", "dashboard", "--run", run, "--connect", ep, "--port", "0", "-q"]
           if mode == "dashboard" else [sys.executable, "-c", DECODING, ep, keys.decision(run)])
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    line = proc.stdout.readline()
    url = re.search(r"http://\S+", line)
    time.sleep(1.0)  # the subscription reaches the publisher
    return proc, url.group(0) if url else None


def _poll(url: str, stop: threading.Event) -> None:
    while not stop.wait(1.0):
        with urllib.request.urlopen(url + "api/snapshot", timeout=10) as r:
            r.read()


def _seen(url: str | None, want: int, timeout_s: float) -> dict | None:
    """The dashboard's snapshot once it has counted ``want`` decisions (or after ``timeout_s``); None: no dashboard."""
    if url is None:
        time.sleep(min(timeout_s, 2.0))  # the other subscribers catch up meanwhile
        return None
    end = time.monotonic() + timeout_s
    while True:
        with urllib.request.urlopen(url + "api/snapshot", timeout=10) as r:
            snap = json.load(r)
        if snap["counts"].get("decisions", 0) >= want or time.monotonic() > end:
            return snap
        time.sleep(0.2)


def _paced(pub: object, payloads: list[bytes], period_s: float) -> list[float]:
    """put() each payload on its own tick; the put() times in µs, sorted."""
    puts = []
    next_t = time.perf_counter()
    for p in payloads:
        next_t += period_s
        time.sleep(max(0.0, next_t - time.perf_counter()))
        t = time.perf_counter()
        pub.put(p)
        puts.append((time.perf_counter() - t) * 1e6)
    return sorted(puts)


def one_run(mode: str, n: int, paced: int, rep: int) -> dict:
    """Publish ``n`` decisions at full speed, let the subscriber catch up, then ``paced`` at 1 kHz."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    run = f"bench-{mode}-{rep}"
    session = open_session(zenoh_config("peer", None, [ep]))
    proc, url = _subscriber(mode, ep, run)
    stop = threading.Event()
    if url:
        threading.Thread(target=_poll, args=(url, stop), daemon=True).start()
    try:
        pub = session.declare_publisher(keys.decision(run), encoding=CONTENT_TYPE,
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        payloads = [encode(Decision(run=run, episode=i // 1000, step=i % 1000, action=i % 4, alpha=0.5,
                                    q_values=[0.1, 0.2, 0.3, 0.4], g_values=[0.5, None, 0.7, 0.8], iterations=100,
                                    decision_ms=4.0, deadline_met=True, params_version=0)) for i in range(n + paced)]
        t0 = time.perf_counter()
        for p in payloads[:n]:
            pub.put(p)
        burst_s = time.perf_counter() - t0
        _seen(url, n, 60)
        puts = _paced(pub, payloads[n:], 0.001)
        snap = _seen(url, n + paced, 60)
        return {"mode": mode, "messages": n, "burst_msgs_per_s": n / burst_s,
                "put_us_p50_1khz": puts[len(puts) // 2], "put_us_p99_1khz": puts[int(len(puts) * 0.99)],
                "dashboard_saw": snap["counts"].get("decisions", 0) if snap else None,
                "dashboard_dropped": snap["dropped"] if snap else None}
    finally:
        stop.set()
        session.close()
        if proc is not None:
            stop_children([proc])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--messages", type=int, default=20000, help="messages of the full-speed burst")
    ap.add_argument("--paced", type=int, default=3000, help="messages at 1 kHz after the burst")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "results" / "dashboard_feed.json"))
    args = ap.parse_args()
    modes = ("none", "dashboard", "decode-in-callback")
    rows = []
    for rep in range(args.repeats):
        for mode in modes:  # interleaved, so a load change on the machine hits every mode alike
            row = one_run(mode, args.messages, args.paced, rep)
            print(json.dumps(row), flush=True)
            rows.append(row)
    summary = {m: {k: statistics.median(r[k] for r in rows if r["mode"] == m)
                   for k in ("burst_msgs_per_s", "put_us_p50_1khz", "put_us_p99_1khz")} for m in modes}
    summary["dashboard"]["saw_all"] = all(r["dashboard_saw"] == args.messages + args.paced for r in rows
                                          if r["mode"] == "dashboard")
    out = {"command": f"python benchmarks/dashboard_feed.py --messages {args.messages} --paced {args.paced} "
                      f"--repeats {args.repeats}",
           "repeats": args.repeats, "medians": summary, "runs": rows}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
