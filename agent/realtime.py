"""Process hygiene for the real-time nodes: no long garbage-collector pauses, a background sweep.

A full collection of CPython's cyclic garbage collector walks every tracked object. After importing
torch, numba, zenoh and gymnasium a node holds ~250k of them, and one full collection stops the
whole process — its Zenoh callbacks included, since they need the GIL — for 60–70 ms on this
machine: longer than the 30 ms between the end of a 20 ms search and a 50 ms deadline. Freezing
what start-up built moves it out of the collector's reach, so later collections only walk the
objects created since (messages, mostly freed by reference counting at once).
"""

from __future__ import annotations

import gc
import logging
import os

log = logging.getLogger(__name__)


def settle_gc() -> int:
    """Collect once, then freeze every surviving object (call when start-up is done); returns the
    number of objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def background_priority() -> str:
    """Give this process the lowest CPU priority the OS allows it: Linux ``SCHED_IDLE`` (it runs only
    on a core nothing else wants; no privilege needed), else nice 19. Returns which one was set."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # type: ignore[attr-defined]
        return "SCHED_IDLE"
    except (AttributeError, OSError) as e:  # not Linux, or a sandbox that forbids it
        log.debug("SCHED_IDLE unavailable (%s); using nice 19", e)
    try:
        os.nice(19 - os.nice(0))
    except OSError:
        return "unchanged"
    return "nice 19"
