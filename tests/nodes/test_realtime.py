"""Process hygiene of the real-time nodes (agent/realtime.py)."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = str(Path(__file__).resolve().parents[2])


def test_settle_gc_freezes_what_start_up_built() -> None:
    from agent.nodes.realtime import settle_gc

    keep = [[i] for i in range(1000)]  # containers alive at "start-up"
    try:
        n = settle_gc()
        assert n >= len(keep) and gc.get_freeze_count() == n
        gc.collect()  # what was frozen stays out of the collector's generations
        assert gc.get_freeze_count() == n
    finally:
        gc.unfreeze()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="scheduling policies are Linux's")
def test_background_priority_in_a_child() -> None:
    code = ("import os; from agent.nodes.realtime import background_priority; how = background_priority(); "
            "pol = os.sched_getscheduler(0); print(how, pol == os.SCHED_IDLE, os.nice(0))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT).stdout.split()
    assert out[0] in ("SCHED_IDLE", "nice")
    if out[0] == "SCHED_IDLE":
        assert out[1] == "True"
    else:
        assert int(out[-1]) == 19
    assert os.sched_getscheduler(0) != os.SCHED_IDLE  # the caller is untouched


def test_rt_priority_range_and_refusal_are_clear() -> None:
    from agent.nodes.realtime import realtime_priority
    from agent.nodes.runtime import StartupError

    for bad in (0, 100, -3):
        with pytest.raises(StartupError, match=r"rt-priority: .* \[1, 99\]"):
            realtime_priority(bad)
    p = subprocess.run([sys.executable, "-m", "agent.cli", "agent", "--env", "cartpole", "--run", "x",
                        "--rt-priority", "0"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "rt-priority" in p.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="scheduling policies are Linux's")
def test_rt_priority_in_a_child_and_its_children_reset() -> None:
    # Where the OS allows SCHED_FIFO the process gets it and a process it spawns does not (the α sweep
    # must never compete at real-time priority); where it refuses, the error says what is needed.
    code = (
        "import os, subprocess, sys\n"
        "from agent.nodes.realtime import realtime_priority\n"
        "from agent.nodes.runtime import StartupError\n"
        "try:\n"
        "    realtime_priority(3)\n"
        "except StartupError as e:\n"
        "    print('refused', e); sys.exit(0)\n"
        "child = subprocess.run([sys.executable, '-c', 'import os; print(os.sched_getscheduler(0))'],\n"
        "                       capture_output=True, text=True).stdout.strip()\n"
        "print('fifo', os.sched_getscheduler(0) & 0xff == os.SCHED_FIFO, int(child) == os.SCHED_OTHER)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT, timeout=60).stdout
    if out.startswith("refused"):
        assert "CAP_SYS_NICE" in out
    else:
        assert out.split() == ["fifo", "True", "True"], out
