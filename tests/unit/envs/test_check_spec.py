"""check_spec: every registered spec passes, and each kind of broken spec is caught and named."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from agent.envs import check_spec, get, names
from agent.envs.check import SpecCheckError
from agent.models.tabular import TabularModel, TabularState


@pytest.mark.parametrize("name", sorted(names()))
def test_every_built_in_spec_passes(name: str) -> None:
    check_spec(get(name), episodes=2, steps=12)


def test_the_users_specs_pass(user_envs) -> None:
    for spec in user_envs.SPECS:
        check_spec(spec, episodes=2, steps=12)


def _problems(spec) -> list[str]:
    with pytest.raises(SpecCheckError) as e:
        check_spec(spec, episodes=2, steps=10)
    assert e.value.name == spec.name
    return e.value.problems


def test_tables_that_do_not_sum_to_one_are_named(user_envs) -> None:
    def leaky(params):
        m = user_envs.chain_model(params)
        m.tables.probs[2, 1] = (0.5, 0.2)
        return m

    problems = _problems(replace(user_envs.CHAIN, name="leaky", model=leaky, world=None))
    assert any("cell 2, action 1 sum to 0.7" in p for p in problems)


def test_a_step_that_draws_from_outside_its_generator_is_impure(user_envs) -> None:
    class Loose(TabularModel):
        def step(self, state, action, rng):
            return super().step(state, action, np.random.default_rng())  # ignores the seed it is given

    def loose(params):
        base = user_envs.chain_model(params)
        return Loose("loose", params, base.tables, base.max_steps)

    spec = replace(user_envs.CHAIN, name="loose", model=loose, world=None)
    check_spec(spec)  # at p = 0 nothing is drawn that shows
    with pytest.raises(SpecCheckError, match="two outcomes"):
        check_spec(spec, params=user_envs.ChainParams(0.5), episodes=3, steps=10)


def test_a_step_that_changes_its_state_is_named(user_envs) -> None:
    @dataclass
    class Cell:
        cell: int
        moves: int

    class Mutating(TabularModel):
        def initial(self, rng):
            return Cell(self.tables.start, 0)

        def step(self, state, action, rng):
            nxt, r, done = super().step(TabularState(state.cell, state.moves), action, rng)
            state.moves += 1  # the bug: the state stepped from moves on
            return Cell(nxt.cell, nxt.moves), r, done

        def key(self, state):
            return (state.cell, state.moves)

    def mutating(params):
        base = user_envs.chain_model(params)
        return Mutating("mutating", params, base.tables, base.max_steps)

    problems = _problems(replace(user_envs.CHAIN, name="mutating", model=mutating, world=None))
    assert any("changed it" in p for p in problems)


def test_params_that_do_not_survive_to_dict_are_named(user_envs) -> None:
    @dataclass(frozen=True)
    class Lossy(user_envs.ChainParams):
        def to_dict(self) -> dict:
            return {"p": round(self.p, 1)}

    spec = replace(user_envs.CHAIN, name="lossy", params=lambda sets: Lossy(float(sets.get("p", "0.25"))),
                   from_dict=lambda d: Lossy(d["p"]), model=user_envs.chain_model)
    assert any("rebuild as" in p for p in _problems(spec))


def test_a_codec_that_decodes_to_another_state_is_named(user_envs) -> None:
    def off_by_one(model, observation, step):
        return TabularState(int(observation[0]) + 1, int(step))

    problems = _problems(replace(user_envs.CHAIN, name="offbyone", decode_observation=off_by_one))
    assert any("decodes to another state" in p for p in problems)


def test_envs_check_on_the_command_line(tmp_path, user_envs) -> None:
    import json
    import subprocess
    import sys

    (tmp_path / "broken_env.py").write_text(
        "from dataclasses import replace\n"
        "import user_envs\n"
        "from agent.envs import register\n"
        "def leaky(params):\n"
        "    m = user_envs.chain_model(params)\n"
        "    m.tables.probs[3, 0] = (0.9, 0.0)\n"
        "    return m\n"
        "register(replace(user_envs.CHAIN, name='leaky', model=leaky, world=None), module='broken_env')\n")
    tests = str(Path(__file__).resolve().parents[2])  # tests/: user_envs.py
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), tests]), "PAMCTS_ENV_MODULES": "broken_env"}
    run = [sys.executable, "-m", "agent.cli", "envs", "--check"]
    ok = subprocess.run(run + ["chain", "cartpole"], capture_output=True, text=True, env=env, timeout=300)
    assert ok.returncode == 0 and "chain: ok" in ok.stdout and "cartpole: ok" in ok.stdout, ok.stderr
    bad = subprocess.run(run + ["leaky", "--json"], capture_output=True, text=True, env=env, timeout=300)
    row = json.loads(bad.stdout.strip().splitlines()[-1])
    assert bad.returncode == 1 and row["env"] == "leaky" and not row["ok"] and "cell 3, action 0" in row["problems"][0]
    unknown = subprocess.run(run + ["nosuch"], capture_output=True, text=True, env=env, timeout=300)
    assert unknown.returncode == 2 and "nosuch" in unknown.stderr and "Traceback" not in unknown.stderr
