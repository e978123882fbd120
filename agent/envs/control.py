"""Acrobot-v1 and MountainCar-v0 as registered specs: compiled models (:mod:`agent.envs.compiled`) whose
world is gymnasium's own env with its attributes set."""

from __future__ import annotations

import dataclasses
from typing import Any

from agent.envs import nsgym
from agent.envs.compiled import COMPILED_SEARCH, compiled_spec
from agent.envs.spec import EstimationSpec
from agent.models.control_params import GYM_ATTRS, AcrobotParams, MountainCarParams


def _acrobot() -> Any:
    from agent.models.acrobot import DYNAMICS

    return DYNAMICS


def _mountaincar() -> Any:
    from agent.models.mountaincar import DYNAMICS

    return DYNAMICS


#: Both are sparse (−1 a step until the goal) and slow next to their step: an action held for 4 steps in the
#: tree and the rollouts sees 4 times as far for the same iterations; the tree stops at 3 edges (12 steps), past
#: which more iterations only searched for the stale value's errors (docs/defaults.md, "Compiled models").
CONTROL_SEARCH = dataclasses.replace(COMPILED_SEARCH, repeat=4, tree_depth=3)
#: MountainCar's stale policy reaches the goal from most states it meets: a leaf is also worth its greedy return
#: where that rollout reaches the goal (``rollout="reach"``, one step an action; docs/defaults.md). Searched without
#: the stale Q, a uniform rollout holds its action 32 steps: a swing, so that some rollouts reach the goal, and the
#: best plan found is kept (docs/defaults.md, "The search alone").
MOUNTAINCAR_SEARCH = dataclasses.replace(CONTROL_SEARCH, rollout="reach", rollout_repeat=1, uniform_repeat=32)

ACROBOT = compiled_spec(
    "acrobot", _acrobot, AcrobotParams, gym_id="Acrobot-v1",
    attrs=GYM_ATTRS,
    summary="Acrobot-v1 (gymnasium's physics, compiled); link masses, lengths, centres of mass, inertia and dt change",
    estimation=EstimationSpec(noise_keys={"link_mass_1": (1e-3, 1e3), "link_mass_2": (1e-3, 1e3)},
                              example_sigma={"link_mass_2": 0.1}),
    example_change={"link_mass_1": "2", "link_mass_2": "2"},
    checkpoint="acrobot",
    drift_keys=("link_mass_1", "link_mass_2"),
    dqn=dict(hidden=(64, 64), steps=200_000, lr=1e-3, batch_size=64, buffer_size=50_000, learning_starts=1_000,
             train_every=4, gradient_steps=1, target_every=1_000, eps_end=0.05, eps_fraction=0.2,
             eval_every=5_000, eval_episodes=10, target_return=-75.0, reselect_top=5),
    nsgym=nsgym.ACROBOT,
    search_config=CONTROL_SEARCH,
    module=__name__,
)

MOUNTAINCAR = compiled_spec(
    "mountaincar", _mountaincar, MountainCarParams, gym_id="MountainCar-v0",
    summary="MountainCar-v0 (gymnasium's physics, compiled); force and gravity change",
    estimation=EstimationSpec(noise_keys={"force": (1e-6, 1.0), "gravity": (1e-6, 1.0)},
                              example_sigma={"force": 0.0001}),
    example_change={"force": "0.0006"},
    checkpoint="mountaincar",
    drift_keys=("force", "gravity"),
    dqn=dict(hidden=(128, 128), steps=200_000, lr=2e-3, lr_final=2e-4, batch_size=128, buffer_size=20_000,
             learning_starts=1_000, train_every=16, gradient_steps=8, target_every=600, eps_end=0.07,
             eps_fraction=0.2, eval_every=5_000, eval_episodes=10, target_return=-100.0, reselect_top=5),
    nsgym=nsgym.MOUNTAINCAR,
    search_config=MOUNTAINCAR_SEARCH,
    module=__name__,
)

SPECS = (ACROBOT, MOUNTAINCAR)
