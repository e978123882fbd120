"""The agent's persistent α-sweep worker, over real Zenoh sessions on 127.0.0.1 (free ports, multicast off):
reused across changes, cancelled by a newer change, respawned when it dies, and seeded from the params
values (two daemons given the same change choose the same α)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from node_helpers import SMALL_SWEEP

from agent.envs import get
from agent.nodes.daemon import AgentDaemon
from agent.nodes.harness import Topology, wait_for
from agent.seeding import sweep_seed
from schemas import keys
from schemas.messages import AlphaSelected, ParamEstimate
from schemas.wire import decode, encode

pytestmark = pytest.mark.zenoh  # every test here opens sessions or starts nodes

#: about 20 s of sweep uncapped; the time cap makes every sweep last ``time_budget_s``
# scored by episodes (the tabular preset's exact score takes milliseconds), more than its 6 s cap allows
LONG_SWEEP = dict(SMALL_SWEEP, grid=tuple(i / 10 for i in range(11)), iterations=100, episodes=20000, horizon=100,
                  time_budget_s=6.0, score="episodes")


def params(p: str) -> dict:
    return get("frozenlake").make_params({"p": p}).to_dict()


class Run:
    """An agent of ``run`` (started), a session that publishes estimates, the AlphaSelected it publishes."""

    def __init__(self, topo: Topology, run: str, sweep=SMALL_SWEEP, seed: int = 0) -> None:
        self.run = run
        self.agent = AgentDaemon("frozenlake", run, topo.session(listen=not topo.sessions), budget_ms=5,
                                 sweep=sweep, seed=seed, alpha="auto")
        self.pub = topo.session()
        self.alphas: list[AlphaSelected] = []
        self.pub.declare_subscriber(keys.alpha(run), lambda s: self.alphas.append(
            decode(AlphaSelected, s.payload.to_bytes())))
        topo.start(self.agent)

    def estimate(self, p: str, seq: int) -> None:
        e = ParamEstimate(run=self.run, env="frozenlake", params=params(p), source="noise-model", seq=seq,
                          wall_time=time.time())
        # again until the agent has it: a just-opened session may not know the agent's subscriber yet
        for _ in range(40):
            self.pub.put(keys.estimate(self.run), encode(e), encoding="application/msgpack")
            if wait_for(lambda: self.agent.version >= seq, 0.25):
                return
        raise AssertionError(f"the agent never got the estimate #{seq}")

    def alpha_for(self, seq: int, timeout: float = 60.0) -> AlphaSelected:
        assert wait_for(lambda: any(a.params_version == seq for a in self.alphas), timeout), f"no α for v{seq}"
        return next(a for a in self.alphas if a.params_version == seq)


@pytest.mark.slow
def test_the_worker_is_warm_at_start_and_reused_across_changes(topo) -> None:
    r = Run(topo, "sw1")
    pid = r.agent.worker.process.pid
    assert r.agent.worker.ready.value == 1  # warmed up before the agent declared itself ready
    t = time.monotonic()
    r.estimate("0.7", 1)
    first = r.alpha_for(1)
    assert time.monotonic() - t < 2.0, "the first change waited for imports / compilation"
    r.estimate("0.5", 2)
    r.alpha_for(2)
    assert r.agent.worker.process.pid == pid and r.agent.worker_respawns == 0
    assert r.agent.alpha == r.alphas[-1].alpha and first.alpha in SMALL_SWEEP["grid"]


@pytest.mark.slow
def test_a_newer_change_cancels_the_running_sweep_and_the_newest_job_runs(topo) -> None:
    r = Run(topo, "sw2", sweep=LONG_SWEEP)
    r.estimate("0.7", 1)
    time.sleep(1.5)  # the sweep of v1 runs (each lasts its 6 s time cap)
    t = time.monotonic()
    r.estimate("0.5", 2)
    time.sleep(0.05)
    r.estimate("0.6", 3)
    r.alpha_for(3, 30)
    waited = time.monotonic() - t
    # not cancelled: the rest of v1 (4.5 s) and then v3 (6 s), or also v2's
    assert waited < 9.0, f"v3's α came {waited:.1f} s after the change: the v1 sweep was not cancelled"
    time.sleep(0.5)
    assert [a.params_version for a in r.alphas] == [3]
    assert r.agent.worker_respawns == 0


@pytest.mark.slow
def test_the_same_change_gives_the_same_alpha_in_two_daemons(topo) -> None:
    a = Run(topo, "sw3a", seed=7)
    b = Run(topo, "sw3b", seed=7)
    b.estimate("0.5", 1_700_000_000_000)  # b saw another change first: another ordinal, another seq
    b.alpha_for(1_700_000_000_000)
    a.estimate("19/30", 1_765_000_000_001)
    b.estimate("19/30", 1_765_000_000_123)
    x, y = a.alpha_for(1_765_000_000_001), b.alpha_for(1_765_000_000_123)
    assert (x.alpha, x.scores) == (y.alpha, y.scores)
    assert sweep_seed(7, params("19/30")) == sweep_seed(7, params("19/30")) != sweep_seed(8, params("19/30"))
    assert sweep_seed(7, params("19/30")) != sweep_seed(7, params("0.5"))


@pytest.mark.slow
def test_a_killed_worker_is_respawned_and_the_job_in_flight_finishes(topo) -> None:
    r = Run(topo, "sw4", sweep={**LONG_SWEEP, "time_budget_s": 2.0})
    old = r.agent.worker.process.pid
    r.estimate("0.7", 1)
    time.sleep(0.8)  # mid-sweep
    os.kill(old, signal.SIGKILL)
    assert wait_for(lambda: r.agent.worker_respawns == 1, 10), "the dead worker was not respawned"
    assert r.agent.worker.process.pid != old
    r.alpha_for(1, 60)  # the job in flight went to the new worker
    r.estimate("0.5", 2)
    r.alpha_for(2, 30)
    assert r.agent.worker.process.pid != old and r.agent.worker_respawns == 1


@pytest.mark.parametrize("argv", [["--help"], ["inject", "--help"], ["watch", "--help"], ["status", "--help"]])
def test_the_cli_starts_without_torch_numba_or_gymnasium(argv: list[str]) -> None:
    """``pamcts --help``, ``inject`` and ``watch`` start in well under a second: the registry and the
    node commands import none of the heavy packages (what inject / watch run imports none either)."""
    code = ("import sys, runpy\n"
            "sys.argv = ['pamcts', *sys.argv[1:]]\n"
            "try:\n    runpy.run_module('agent.cli', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            "import agent.nodes.runtime, schemas.messages, schemas.wire  # what inject and watch import to run\n"
            "print(sorted(m for m in ('torch', 'numba', 'gymnasium') if m in sys.modules))\n")
    p = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.slow
def test_the_worker_does_not_outlive_a_killed_agent() -> None:
    """``pamcts agent`` killed with SIGKILL (it cannot tell its sweep worker to stop): the worker notices
    that its parent is gone and exits within a few seconds."""
    import psutil

    from agent.nodes.harness import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    agent = subprocess.Popen([sys.executable, "-m", "agent.cli", "agent", "--env", "frozenlake", "--run", "orphan",
                              "--listen", ep, "--budget-ms", "5", "--alpha", "auto"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        def workers() -> list:
            return [c for c in psutil.Process(agent.pid).children() if "spawn_main" in " ".join(c.cmdline())]

        assert wait_for(lambda: bool(workers()), 60), "no sweep worker"
        worker = workers()[0]
        time.sleep(2.0)
        agent.kill()
        agent.wait(10)
        # warm-up (imports, compilation) may still be running on a loaded machine; then one check interval
        def gone() -> bool:
            try:
                return not worker.is_running() or worker.status() == psutil.STATUS_ZOMBIE
            except psutil.NoSuchProcess:
                return True

        assert wait_for(gone, 60), "the sweep worker outlived its agent"
    finally:
        if agent.poll() is None:
            agent.kill()
