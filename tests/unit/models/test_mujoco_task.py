"""The MuJoCo task (Ant-v5) step for step against gymnasium's own env, bit for bit, and its input checks."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from agent.errors import ParamError
from agent.models.mujoco_params import ANT_TORSO_MASS, MujocoParams
from agent.models.mujoco_task import MujocoTask

CHANGED = MujocoParams(torso_mass=2 * ANT_TORSO_MASS, gravity=1.5 * 9.81, friction=0.5)


@pytest.fixture(scope="module")
def task() -> MujocoTask:
    return MujocoTask()


def gym_ant(params: MujocoParams) -> gym.Env:
    """gymnasium's Ant-v5 with ``params`` applied to its model by hand, as NS-Gym's MujocoWrapper applies them."""
    env = gym.make("Ant-v5")
    model, data = env.unwrapped.model, env.unwrapped.data
    model.body_mass[model.body("torso").id] = params.torso_mass
    model.opt.gravity[2] = -params.gravity
    model.geom_friction[:, 0] *= params.friction
    mujoco.mj_setConst(model, data)
    return env


@pytest.mark.parametrize("params", [MujocoParams(), CHANGED], ids=["default", "changed"])
def test_each_step_matches_gymnasium(task: MujocoTask, params: MujocoParams) -> None:
    """From gymnasium's reset state, 100 steps of random actions (float32, some outside the ctrl range, on
    through terminations) give gymnasium's observation, reward and terminated exactly, and the state the task
    carries alone stays gymnasium's."""
    task = task.with_params(params)
    env = gym_ant(params)
    raw = env.unwrapped
    obs, _ = env.reset(seed=5)
    state = task.state_from_data(raw.data)
    assert np.array_equal(task.observe(state), obs)
    rng = np.random.default_rng(0)
    terminations = 0
    for _ in range(100):
        action = rng.uniform(-1.3, 1.3, task.act_dim).astype(np.float32)
        obs, reward, terminated, _, _ = raw.step(action)
        state, r, t = task.step(state, action)
        assert np.array_equal(task.observe(state), obs)
        assert r == reward and t == terminated
        assert np.array_equal(state, task.state_from_data(raw.data))
        terminations += t
    env.close()
    assert params == CHANGED or terminations > 0  # the default run does reach unhealthy states


def test_state_layout_and_sizes(task: MujocoTask) -> None:
    env = gym.make("Ant-v5")
    obs, _ = env.reset(seed=0)
    data = env.unwrapped.data
    state = task.state_from_data(data)
    m = task.model
    assert (task.state_size, task.obs_dim, task.act_dim, task.max_steps) == (130, 105, 8, 1000)
    assert obs.shape == (task.obs_dim,)
    assert np.array_equal(state[1:1 + m.nq], data.qpos) and np.array_equal(state[1 + m.nq:1 + m.nq + m.nv], data.qvel)
    assert np.array_equal(task.low, -np.ones(8)) and np.array_equal(task.high, np.ones(8))
    assert task.low.dtype == np.float64
    assert task.dt == env.unwrapped.dt
    assert ANT_TORSO_MASS == env.unwrapped.model.body_mass[env.unwrapped.model.body("torso").id]


def test_initial_is_gymnasiums_reset(task: MujocoTask) -> None:
    env = gym.make("Ant-v5")
    obs, _ = env.reset(seed=42)
    state = task.initial(np.random.default_rng(42))
    assert np.array_equal(state, task.state_from_data(env.unwrapped.data))
    assert np.array_equal(task.observe(state), obs)
    assert np.array_equal(task.initial(np.random.default_rng(42)), state)
    assert np.array_equal(task.initial(None), task.initial(None))
    assert not np.array_equal(task.initial(np.random.default_rng(43)), state)


def rollout(task: MujocoTask, steps: int = 20) -> np.ndarray:
    state = task.initial(np.random.default_rng(0))
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, task.act_dim))
    for action in actions:
        state, _, _ = task.step(state, action)
    return state


@pytest.mark.parametrize("change", [{"torso_mass": 1.0}, {"gravity": 5.0}, {"friction": 0.3}])
def test_each_param_changes_the_trajectory(task: MujocoTask, change: dict) -> None:
    assert not np.array_equal(rollout(task.with_params(MujocoParams(**change))), rollout(task))


def test_set_params_restores_the_base_model() -> None:
    """A params change copies from the kept base model: going back gives the compiled model's arrays again."""
    task = MujocoTask()
    before = rollout(task)
    mass, invweight = task.model.body_mass.copy(), task.model.dof_invweight0.copy()
    task.set_params(CHANGED)
    assert task.model.opt.gravity[2] == -CHANGED.gravity and task.params is CHANGED
    assert not np.array_equal(task.model.dof_invweight0, invweight)  # mj_setConst ran
    task.set_params(MujocoParams())
    assert np.array_equal(task.model.body_mass, mass) and np.array_equal(task.model.dof_invweight0, invweight)
    assert np.array_equal(rollout(task), before)


def test_step_batch_equals_steps(task: MujocoTask) -> None:
    """Rows in lockstep through the one scratch MjData give what one ``step`` at a time gives."""
    n, rng = 6, np.random.default_rng(5)
    states = np.stack([task.initial(rng) for _ in range(n)])
    rows = [s.copy() for s in states]
    out = np.empty_like(states)
    for _ in range(30):
        actions = rng.uniform(-1.2, 1.2, (n, task.act_dim))
        nxt, rewards, terminated = task.step_batch(states, actions, out=out)
        assert nxt is out
        for i in range(n):
            rows[i], r, t = task.step(rows[i], actions[i])
            assert np.array_equal(nxt[i], rows[i]) and rewards[i] == r and terminated[i] == t
        obs = task.observe_batch(nxt)
        assert np.array_equal(obs, np.stack([task.observe(row) for row in rows]))
        states = nxt.copy()


@pytest.mark.parametrize("field,value", [("torso_mass", 0.0), ("torso_mass", -1.0), ("torso_mass", float("nan")),
                                         ("gravity", -9.81), ("friction", 0.0), ("friction", "much")])
def test_bad_params_are_refused(field: str, value: object) -> None:
    with pytest.raises(ParamError) as e:
        MujocoParams(**{field: value})
    assert e.value.field == field and ("range" in e.value.message or "number" in e.value.message)


def test_bad_input_is_refused(task: MujocoTask) -> None:
    state = task.initial(None)
    cases = [
        ("action", lambda: task.step(state, np.zeros(7))),
        ("action", lambda: task.step(state, np.full(8, np.nan))),
        ("state", lambda: task.step(state[:-1], np.zeros(8))),
        ("state", lambda: task.observe(state[None])),
        ("states", lambda: task.step_batch(state, np.zeros((1, 8)))),
        ("actions", lambda: task.step_batch(np.stack([state] * 2), np.zeros((3, 8)))),
        ("params", lambda: task.set_params({"gravity": 1.0})),
        ("env_id", lambda: MujocoTask("CartPole-v1")),
        ("env_id", lambda: MujocoTask("HalfCheetah-v5")),
        ("env_id", lambda: MujocoTask("NoSuchEnv-v0")),
    ]
    for field, call in cases:
        with pytest.raises(ParamError) as e:
            call()
        assert e.value.field == field, (field, str(e.value))


def test_gym_kwargs_are_read() -> None:
    """Options given to ``gymnasium.make`` reach the task: here no contact forces in the observation."""
    task = MujocoTask(include_cfrc_ext_in_observation=False, ctrl_cost_weight=0.1, max_episode_steps=50)
    env = gym.make("Ant-v5", include_cfrc_ext_in_observation=False, ctrl_cost_weight=0.1)
    obs, _ = env.reset(seed=1)
    state = task.state_from_data(env.unwrapped.data)
    assert task.obs_dim == 27 and task.max_steps == 50 and np.array_equal(task.observe(state), obs)
    action = np.full(8, 0.5)
    obs, reward, _, _, _ = env.step(action)
    state, r, _ = task.step(state, action)
    assert np.array_equal(task.observe(state), obs) and r == reward
