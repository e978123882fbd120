"""The environment registry: lookups, registration by a Python call and by an installed package's entry point."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from agent import envs
from agent.envs import EnvSpec
from agent.models.base import ParamError

ROOT = Path(__file__).resolve().parents[3]

#: A package of someone else's: one tabular environment (a 1-D chain), found through its entry point.
PLUGIN = '''
from agent.envs import EnvSpec, number_params
from agent.models.tabular import TabularModel, new_tables
from dataclasses import dataclass


@dataclass(frozen=True)
class ChainParams:
    p: float = 0.0

    def to_dict(self):
        return {"p": self.p}


def chain_model(params):
    n = 6
    t = new_tables(n, 2, 2, 0)
    for s in range(n):
        for a in range(2):
            if s == n - 1:
                t.probs[s, a] = (1.0, 0.0)
                t.nxt[s, a] = s
                t.done[s, a] = True
                continue
            want = min(s + 1, n - 1) if a == 1 else max(s - 1, 0)
            for k, (prob, nxt) in enumerate(((1.0 - params.p, want), (params.p, max(s - 1, 0)))):
                t.probs[s, a, k] = prob
                t.nxt[s, a, k] = nxt
                t.rbase[s, a, k] = 1.0 if nxt == n - 1 else 0.0
                t.done[s, a, k] = nxt == n - 1
    return TabularModel("chain", params, t, 30)


SPEC = EnvSpec(name="chain", set_keys=("p",), params=lambda sets: number_params(ChainParams, sets),
               model=chain_model, summary="a six-cell chain")
'''


def _install_plugin(tmp: Path) -> dict[str, str]:
    """A package on sys.path with its dist-info, as ``pip install`` leaves it (no pip, no network)."""
    (tmp / "chainenv.py").write_text(PLUGIN)
    info = tmp / "chainenv-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: chainenv\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[pamcts.envs]\nchain = chainenv:SPEC\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp), os.environ.get("PYTHONPATH", "")])}


def _cli(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agent.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.slow
def test_an_installed_package_is_found_by_the_cli_through_its_entry_point(tmp_path: Path) -> None:
    env = _install_plugin(tmp_path)
    listed = _cli(["envs", "--json"], env)
    assert listed.returncode == 0, listed.stderr
    rows = {r["env"]: r for r in map(json.loads, listed.stdout.splitlines())}
    assert rows["chain"]["tabular"] and rows["chain"]["summary"] == "a six-cell chain"
    ev = _cli(["evaluate", "--env", "chain", "--set", "p=0.2", "--method", "pamcts", "--alpha", "0.5",
               "--q", "stale-vi", "--iterations", "50", "--episodes", "6", "--workers", "2", "--json"], env)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout.strip().splitlines()[-1])
    assert result["env"] == "chain" and result["workers"] == 2 and 0.0 <= result["mean_return"] <= 1.0
    assert 0.0 < result["optimal_value"] <= 1.0


def test_a_broken_plugin_is_logged_and_the_others_still_load(tmp_path: Path) -> None:
    env = _install_plugin(tmp_path)
    (tmp_path / "chainenv-0.1.dist-info" / "entry_points.txt").write_text(
        "[pamcts.envs]\nchain = chainenv:SPEC\nbroken = no_such_module:SPEC\n")
    listed = _cli(["envs"], env)
    assert listed.returncode == 0, listed.stderr
    assert "chain" in listed.stdout and "cartpole" in listed.stdout
    assert "broken = no_such_module:SPEC not loaded" in listed.stderr


def test_unknown_names_list_the_registered_ones() -> None:
    with pytest.raises(ParamError, match=r"env: unknown environment 'pong'; accepted: cartpole, frozenlake"):
        envs.get("pong")
    with pytest.raises(ParamError, match="map"):
        envs.make_params("cartpole", {"map": "4x4"})


def test_register_refuses_a_second_spec_of_a_name_unless_told_to_replace() -> None:
    base = envs.get("cliffwalking")
    twin = EnvSpec(name="cliffwalking", set_keys=base.set_keys, params=base.params, model=base.model)
    with pytest.raises(ParamError, match="already registered"):
        envs.register(twin)
    with pytest.raises(ParamError, match="expected an EnvSpec"):
        envs.register("cliffwalking")  # type: ignore[arg-type]
    with pytest.raises(ParamError, match="name"):
        EnvSpec(name="a b", set_keys=(), params=base.params, model=base.model)
    copy = EnvSpec(name="cliff-copy", set_keys=base.set_keys, params=base.params, model=base.model)
    try:
        envs.register(copy)
        assert envs.get("cliff-copy") is copy and "cliff-copy" in envs.names()
        assert copy.tabular and copy.make_search(copy.make_params({"p": "0.1"})).model.params.p == 0.1
        world = copy.make_world(copy.make_params({"p": "0.3"}))  # no world registered: played in the model
        world.reset(5)
        assert world.model_state() == (36, 0) and world.step(0)[1:] == (0.0, False, False)  # UP, or a slip down
    finally:
        envs.unregister("cliff-copy")
    assert "cliff-copy" not in envs.names()


def test_a_spec_registered_by_a_python_call_reaches_spawned_processes(tmp_path: Path) -> None:
    (tmp_path / "chainenv.py").write_text(PLUGIN + "\nfrom agent.envs import register\nregister(SPEC)\n")
    code = textwrap.dedent("""
        import multiprocessing as mp, os, sys
        import chainenv  # registers "chain" by a Python call


        def child(q):
            from agent.envs import names
            q.put("chain" in names())


        if __name__ == "__main__":
            assert "chainenv" in os.environ["PAMCTS_ENV_MODULES"].split(",")
            ctx = mp.get_context("spawn")
            q = ctx.Queue()
            p = ctx.Process(target=child, args=(q,))
            p.start()
            print(q.get(timeout=60))
            p.join()
    """)
    script = tmp_path / "main.py"
    script.write_text(code)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    env.pop("PAMCTS_ENV_MODULES", None)
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


def test_merge_sets_and_the_wire_form_come_from_the_spec() -> None:
    lake = envs.get("frozenlake")
    assert lake.merge_sets({"p": "0.5", "map": "4x4"}, {"slip": "1,0,0"}) == {"map": "4x4", "slip": "1,0,0"}
    params = lake.make_params({"map": "8x8", "p": "0.9"})
    assert lake.params_from_dict(params.to_dict()) == params
    assert lake.stationary_params(params) == lake.make_params({"map": "8x8"})
    with pytest.raises(ParamError, match="unknown field"):
        lake.params_from_dict({"p": 0.5})
    cart = envs.get("cartpole")
    with pytest.raises(ParamError, match="gravity: expected a number"):
        cart.params_from_dict({"gravity": "9.8"})


def test_a_change_may_not_set_the_keys_that_define_the_problem() -> None:
    from schemas.messages import ChangeCommand

    with pytest.raises(ParamError, match="map: fixed for a run of frozenlake.*a change may set: p, slip"):
        envs.get("frozenlake").check_change({"map": "4x4"})
    with pytest.raises(ParamError, match="rows: fixed for a run"):
        envs.get("cliffwalking").check_change({"rows": "5", "p": "0.1"})
    assert envs.get("cliffwalking").check_change({"p": "0.1"}).p == 0.1
    with pytest.raises(ValueError, match="set.map: fixed for a run"):
        ChangeCommand(run="r", env="frozenlake", set={"map": "4x4"}, seq=1)


def test_threads_that_look_up_at_once_all_see_the_loaded_registry() -> None:
    """The first lookups of a fresh process, from eight threads at once: each finds cartpole (a thread must
    not see the registry half loaded, as a node's publisher threads did)."""
    code = (
        "import threading\n"
        "from agent.envs.registry import get\n"
        "barrier, errors = threading.Barrier(8), []\n"
        "def look():\n"
        "    barrier.wait()\n"
        "    try:\n"
        "        get('cartpole')\n"
        "    except Exception as e:\n"
        "        errors.append(repr(e))\n"
        "threads = [threading.Thread(target=look) for _ in range(8)]\n"
        "[t.start() for t in threads]\n"
        "[t.join() for t in threads]\n"
        "print(len(errors), errors[:1])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("0 "), out.stdout


def test_spec_groups_take_their_fields_grouped_or_flat() -> None:
    """``wire`` and ``estimation`` group a spec's fields; the old flat keywords still build the same spec and
    read the same, and a flat one given beside its group changes the group's."""
    from dataclasses import replace

    from agent.envs import EstimationSpec, WireCodec

    base = envs.get("cliffwalking")

    def decode(model, obs, step):
        return obs

    grouped = EnvSpec(name="g", set_keys=base.set_keys, params=base.params, model=base.model,
                      wire=WireCodec(decode_observation=decode),
                      estimation=EstimationSpec(noise_keys={"p": (0.0, 1.0)}))
    flat = EnvSpec(name="g", set_keys=base.set_keys, params=base.params, model=base.model,
                   decode_observation=decode, noise_keys={"p": (0.0, 1.0)})
    assert grouped == flat and flat.wire.decode_observation is decode and flat.decode_observation is decode
    assert flat.noise_keys == {"p": (0.0, 1.0)} and flat.estimation.estimator is None
    changed = replace(grouped, name="h", noise_keys={"p": (0.0, 0.5)})
    assert changed.estimation.noise_keys == {"p": (0.0, 0.5)} and changed.wire == grouped.wire
    with pytest.raises(TypeError, match="unexpected keyword argument 'decoder'"):
        EnvSpec(name="x", set_keys=(), params=base.params, model=base.model, decoder=decode)


def test_the_ant_without_mujoco_is_a_clear_error_and_warm_skips_it(monkeypatch, capsys) -> None:
    """A base install has no mujoco: building the Ant's model says which extra installs it, the registry still lists
    the Ant (not tabular), and ``pamcts warm`` skips it unless it is asked for by name (exit 2 then)."""
    import argparse
    import importlib.util

    from agent.cli import warm as warm_cli
    from agent.envs import get
    from agent.errors import MissingDependency
    from agent.models import mujoco_model
    from agent.nodes import daemon

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mujoco" else real(name, *a))
    mujoco_model.base_task.cache_clear()
    try:
        with pytest.raises(MissingDependency, match=r"pamcts\[mujoco\]"):
            get("ant").make_model()
        assert get("ant").tabular is False

        def fake_warm(env: str) -> None:
            if env == "ant":
                get(env).make_model()

        monkeypatch.setattr(daemon, "warm", fake_warm)
        assert warm_cli.run(argparse.Namespace(env=None)) == 0
        assert '"skipped"' in capsys.readouterr().out
        with pytest.raises(MissingDependency):
            warm_cli.run(argparse.Namespace(env=["ant"]))
    finally:
        mujoco_model.base_task.cache_clear()
