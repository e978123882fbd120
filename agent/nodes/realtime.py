"""Process hygiene for the real-time nodes: no long garbage-collector pauses, a background sweep.

A full collection of CPython's cyclic garbage collector walks every tracked object. After importing
torch, numba, zenoh and gymnasium a node holds ~250k of them, and one full collection stops the
whole process — its Zenoh callbacks included, since they need the GIL — for 60–70 ms on this
machine: longer than the 30 ms between the end of a 20 ms search and a 50 ms deadline. Freezing
what start-up built (``NodeCore.ready()`` does, before it declares the node alive) moves it out of
the collector's reach, so later collections only walk the objects created since (messages, mostly
freed by reference counting at once).

``--rt-priority N`` (the nodes' option) goes further where the OS allows it: a real-time scheduling
class, so that no ordinary process on the machine can delay a tick, a delivery or a decision.
"""

from __future__ import annotations

import gc
import logging
import os

log = logging.getLogger(__name__)


def settle_gc() -> int:
    """Collect once, then freeze every surviving object; returns the number of objects frozen. Every
    node calls it when start-up is done, from ``NodeCore.ready()``."""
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


def realtime_priority(priority: int) -> str:
    """Put this process under ``SCHED_FIFO`` at ``priority`` (1–99) — call it before the Zenoh session
    opens, so that the threads Zenoh starts inherit it. Children start with the normal policy
    (``SCHED_RESET_ON_FORK``), so the α-sweep process never competes at real-time priority.

    Raises :class:`agent.nodes.runtime.StartupError` naming ``rt-priority`` when the value is out of range or
    the OS refuses (it needs root or ``CAP_SYS_NICE``, e.g. ``setcap cap_sys_nice+ep`` on the Python
    binary, or an ``rtprio`` limit in ``/etc/security/limits.conf``).
    """
    from agent.errors import StartupError

    if not isinstance(priority, int) or not 1 <= priority <= 99:
        raise StartupError(f"rt-priority: {priority!r} is outside the accepted range [1, 99]")
    if not hasattr(os, "SCHED_FIFO"):
        raise StartupError("rt-priority: real-time scheduling classes need Linux")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), os.sched_param(priority))
    except PermissionError:
        raise StartupError(f"rt-priority: the OS refused SCHED_FIFO {priority} (needs root or CAP_SYS_NICE, or an "
                           "rtprio limit); run without --rt-priority") from None
    return f"SCHED_FIFO {priority}"
