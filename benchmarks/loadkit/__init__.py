"""What the load benchmarks share (``deadlines.py``, ``flood.py``, ``change_to_alpha.py``, ``daemon_quality.py``):
imported as ``loadkit`` from this folder, which is on ``sys.path`` when a benchmark runs."""

from loadkit.hostile import (
    BAD_OBS,
    BAD_PARAMS,
    BAD_SETS,
    GENERIC_KINDS,
    GRAVITIES,
    KEY_KINDS,
    N_ACTIONS,
    OBS,
    OTHER_ENV,
    VALID_KINDS,
    VALID_SET,
    ChangeInjector,
    Flooder,
    Hostile,
    deadline_mix,
    kinds_for,
)
from loadkit.nodes import (
    REPO,
    Nodes,
    Sampler,
    child_pids,
    cpu_s,
    exit_on_sigterm,
    node_status_of,
    rejected_of,
    rss_mb,
    stats,
    steal_report,
    steal_s,
    sweep_child,
    teardown,
    wait_for_token,
    wait_until,
)
from loadkit.report import brief, pyplot, save_figure, write_report
from loadkit.watch import KEY_NAMES, MESSAGE_OF, Watcher, await_first_decision, key_expr, sweep_fraction

__all__ = ["BAD_OBS", "BAD_PARAMS", "BAD_SETS", "ChangeInjector", "Flooder", "GENERIC_KINDS", "GRAVITIES", "Hostile",
           "KEY_KINDS", "KEY_NAMES", "MESSAGE_OF", "N_ACTIONS", "Nodes", "OBS", "OTHER_ENV", "REPO",
           "Sampler", "VALID_KINDS", "VALID_SET", "Watcher", "await_first_decision", "brief", "child_pids",
           "cpu_s", "deadline_mix", "exit_on_sigterm", "key_expr", "kinds_for", "node_status_of", "pyplot",
           "rejected_of", "rss_mb", "save_figure", "stats", "steal_report", "steal_s", "sweep_child",
           "sweep_fraction", "teardown", "wait_for_token", "wait_until", "write_report"]
