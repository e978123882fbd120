"""Process hygiene of the real-time nodes (agent/realtime.py)."""

from __future__ import annotations

import gc
import os
import subprocess
import sys

import pytest


def test_settle_gc_freezes_what_start_up_built() -> None:
    from agent.realtime import settle_gc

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
    code = ("import os; from agent.realtime import background_priority; how = background_priority(); "
            "pol = os.sched_getscheduler(0); print(how, pol == os.SCHED_IDLE, os.nice(0))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=os.path.dirname(os.path.dirname(__file__))).stdout.split()
    assert out[0] in ("SCHED_IDLE", "nice")
    if out[0] == "SCHED_IDLE":
        assert out[1] == "True"
    else:
        assert int(out[-1]) == 19
    assert os.sched_getscheduler(0) != os.SCHED_IDLE  # the caller is untouched
