"""NS-Gym's own envs as the simulator's world: the params it publishes follow NS-Gym's schedulers, over real
Zenoh sessions on 127.0.0.1 (free ports, multicast scouting off), and the options that do not fit are refused."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("ns_gym", reason="ns-gym is an optional extra: pip install -e '.[nsgym]'")

from node_helpers import LockstepAgent, cli_run  # noqa: E402

from agent.envs import get  # noqa: E402
from agent.models import ParamError  # noqa: E402
from agent.worlds.nsgym import SCENARIOS, NSGymWorld  # noqa: E402
from schemas import keys  # noqa: E402
from schemas.messages import ChangeCommand  # noqa: E402
from schemas.wire import encode  # noqa: E402
from simulator_node.node import SimulatorNode  # noqa: E402


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_the_lake_worlds_params_follow_its_scheduler() -> None:
    """p falls by 0.025 at the start of every step: after step t the params are those of the move at t."""
    spec = get("frozenlake")
    world = NSGymWorld(spec, SCENARIOS["lake"])
    world.reset(5)
    assert world.params == spec.make_params(SCENARIOS["lake"].sets)  # the 4x4 map, p = 1
    rng = np.random.default_rng(0)
    for t in range(6):
        _, _, term, trunc = world.step(int(rng.integers(4)))
        assert world.params.slip[0] == pytest.approx(max(0.0, 1 - 0.025 * (t + 1)))
        assert world.params.slip == pytest.approx(tuple(world.env.transition_prob))
        assert world.model_state().cell == int(world.obs)
        if term or trunc:
            break
    world.reset(6)
    assert world.params.slip[0] == 1.0  # NS-Gym restores the initial params at a reset
    with pytest.raises(ParamError, match="set"):
        world.set_params(spec.make_params({"map": "4x4", "p": "0.5"}))


def test_the_cart_worlds_state_is_the_envs() -> None:
    spec = get("cartpole")
    world = NSGymWorld(spec, SCENARIOS["cart"])
    world.reset(1)
    world.step(0)
    world.step(1)
    assert world.params.masspole == pytest.approx(0.3)
    assert tuple(world.model_state()) == pytest.approx(tuple(float(v) for v in world.env.unwrapped.state))


def test_the_simulator_publishes_every_value_the_schedulers_move_to(topo) -> None:
    """Lockstep, the test as the agent: one TrueParams version per step, each the env's params after that
    step; an injected change is refused and counted."""
    run = "nsgymworld"
    sim = SimulatorNode("frozenlake", run, topo.session(listen=True), mode="lockstep", seed=3,
                        lockstep_timeout_s=1.0, nsgym="lake")
    me = LockstepAgent(topo.session(), run)
    topo.start(sim)
    seen = 0
    me.session.put(keys.change(run), encode(ChangeCommand(run=run, env="frozenlake", set={"p": "0.5"}, seq=1)))
    while seen < 12:
        s = me.state(seen)
        seen += 1
        me.answer(s, 1, 4)
    with me.cv:
        got = [(s.step, me.true[s.params_version]["slip"][0]) for s in me.states[:seen] if s.params_version in me.true]
    assert len(got) >= 10
    for step, p in got:
        assert p == pytest.approx(max(0.0, 1 - 0.025 * step))  # step 0 of an episode: the initial p = 1
    assert sim.core.rejected.get("nsgym-world") == 1


@pytest.mark.slow
def test_options_that_do_not_fit_an_nsgym_world_exit_2_naming_them() -> None:
    for argv, field in ((("--env", "cartpole", "--nsgym", "lake"), "env"),
                        (("--env", "frozenlake", "--nsgym", "pond"), "nsgym"),
                        (("--env", "frozenlake", "--nsgym", "lake", "--set", "p=0.5"), "set"),
                        (("--env", "frozenlake", "--nsgym", "lake", "--drift", "p=-0.01"), "drift")):
        out = cli_run("simulator", *argv, "--run", "bad")
        assert out.returncode == 2 and field in out.stderr and "Traceback" not in out.stderr, (argv, out.stderr)
    out = cli_run("demo", "--nsgym", "pond", "--duration", "1")
    assert out.returncode == 2 and "nsgym" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_the_demo_runs_on_nsgyms_lake() -> None:
    """The three nodes on NS-Gym's own FrozenLake: every step a new params version, the detector's drift
    estimates, the agent deciding; no message refused."""
    import json
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "agent.cli", "demo", "--nsgym", "lake", "--duration", "10",
                        "--run", "nsgymdemo", "--json-summary"], capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["env"] == "frozenlake" and r["decisions"] > 20 and r["episodes"] >= 2
    assert r["changes_applied"] > r["episodes"]  # p moves at every step
    reasons = {k for by in r["rejected_by_node"].values() for k in by}
    assert reasons <= {"stale-decision"}, reasons
