"""Where the cells of a long experiment run: a local pool of spawned processes, or Ray tasks.

``reproduce``, ``evaluate`` and the quality suite hand their tasks to ``map_unordered(fn, tasks)``, which
yields ``(task, fn(task))`` as each finishes; a task is seeded by what it is, not by where it runs, so both
backends give identical numbers.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from agent.models import ParamError

BACKENDS = ("local", "ray")


def make_backend(name: str, workers: int, address: str | None = None) -> Any:
    """The backend named ``name`` with ``workers`` processes (Ray: CPUs of a local cluster, or ``address``'s)."""
    if name not in BACKENDS:
        raise ParamError("backend", f"{name!r}; accepted: {', '.join(BACKENDS)}")
    return RayBackend(workers, address) if name == "ray" else LocalBackend(workers)


class LocalBackend:
    """A pool of spawned worker processes (never fork: a Zenoh session or torch threads may exist)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)

    def map_unordered(self, fn: Callable, tasks: list[Any]) -> Iterable[tuple[Any, Any]]:
        futs = {self.ex.submit(fn, t): t for t in tasks}
        pending = set(futs)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield futs[f], f.result()

    def close(self) -> None:
        self.ex.shutdown(cancel_futures=True)


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
    try:
        os.nice(5)
    except OSError:
        pass


class RayBackend:
    """The same chunks as Ray tasks: a local Ray cluster, or the one at ``address``."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ParamError("backend", "ray is not installed; pip install -e '.[ray]'") from None
        self.ray = ray
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=workers, **kw)
        self._remote = ray.remote(num_cpus=1)(_ray_call)

    def map_unordered(self, fn: Callable, tasks: list[Any]) -> Iterable[tuple[Any, Any]]:
        refs = {self._remote.remote(fn, t): t for t in tasks}
        pending = list(refs)
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for r in done:
                yield refs[r], self.ray.get(r)

    def close(self) -> None:
        self.ray.shutdown()


def _ray_call(fn: Callable, task: Any) -> Any:
    import torch

    torch.set_num_threads(1)
    return fn(task)


__all__ = ["BACKENDS", "LocalBackend", "RayBackend", "make_backend"]
