"""gymnasium's Ant-v5 as a pure generative model over the ``mujoco`` package: params, start states, steps.

:class:`MujocoTask` reads gymnasium's env once (its compiled ``MjModel``, ``frame_skip``, reward weights,
healthy range and observation options) and then never calls gymnasium again: it owns a copy of the model with
:class:`MujocoParams` applied and one ``MjData`` scratch, and steps, rewards and observes exactly as
``gymnasium/envs/mujoco/ant_v5.py`` does (bit for bit, checked step by step in the tests).

Params and NS-Gym's names (``ns_gym/wrappers/mujoco_env.py``, ``param_look_up("AntEnv", ...)``):

- ``torso_mass`` is NS-Gym's ``torso_mass``: ``model.body_mass`` of the body ``torso`` in kg (the competition's
  ``ExampleNSAnt-v0`` scales it by 0.9). As in NS-Gym only the mass changes, not the inertia.
- ``gravity`` is the magnitude of NS-Gym's ``gravity``: NS-Gym's key is the vector ``model.opt.gravity`` and its
  update functions change the z component, so NS-Gym's ``gravity[2] == -gravity``.
- ``friction`` has no NS-Gym twin. NS-Gym's ``floor_friction`` sets the floor geom's sliding friction alone, but
  MuJoCo gives a contact the larger of its two geoms' frictions and the Ant's legs have 1.0, so a floor friction
  below 1 changes nothing. ``friction`` scales every geom's sliding friction (``geom_friction[:, 0]``) instead.

After a change the model's derived constants are recomputed with ``mj_setConst``, as NS-Gym's
``_dependency_resolver`` does (the constraint solver reads ``dof_invweight0``, which depends on the masses).

The state vector (``state_size`` float64 numbers, 130 for Ant) is:

- ``[0, k)``: ``mj_getState`` with :data:`PHYSICS_SPEC` = FULLPHYSICS | WARMSTART (time, qpos, qvel, act,
  plugin state and ``qacc_warmstart``). FULLPHYSICS alone does not reproduce gymnasium: the Newton solver starts
  from ``qacc_warmstart`` and a trajectory restored without it parts from gymnasium's within 3 steps. The USER
  part of INTEGRATION is not needed: ``ctrl`` is set by every step and the applied forces stay zero.
- ``[k, k + 2)``: the main body's ``xpos[:2]`` as ``MjData`` holds it after the step. Ant-v5's forward reward
  is the change of that array over a step, and after ``mj_step`` with RK4 it is the kinematics of the last
  Runge-Kutta stage, not of the state's qpos; it cannot be recomputed from the physics state.
- ``[k + 2, k + 2 + 6 * nbody)``: ``cfrc_ext`` after the step (the observation's contact forces and the contact
  cost), also a by-product of the last stage (zeros at a start state, as after gymnasium's reset).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium
import mujoco
import numpy as np

from agent.errors import ParamError
from agent.models.base import check_max_steps, start_rng
from agent.models.mujoco_params import MujocoParams

#: What ``mj_getState`` saves: enough for ``mj_setState`` + ``mj_step`` to continue gymnasium's trajectory exactly.
PHYSICS_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART

@dataclass(frozen=True)
class AntOptions:
    """Ant-v5's reward, termination and observation options, read from gymnasium's env."""

    frame_skip: int
    forward_reward_weight: float
    ctrl_cost_weight: float
    contact_cost_weight: float
    healthy_reward: float
    terminate_when_unhealthy: bool
    healthy_z_range: tuple[float, float]
    contact_force_range: tuple[float, float]
    main_body: int
    reset_noise_scale: float
    exclude_current_positions: bool
    include_cfrc_ext: bool
    max_steps: int


def _make_env(env_id: str, gym_kwargs: dict) -> gymnasium.Env:
    """``gymnasium.make(env_id, **gym_kwargs)``, its errors as ParamErrors naming the argument."""
    try:
        return gymnasium.make(env_id, **gym_kwargs)
    except gymnasium.error.Error as e:
        raise ParamError("env_id", f"{env_id!r}: {e}") from None
    except TypeError as e:
        raise ParamError("gym_kwargs", f"{gym_kwargs!r}: {e}") from None


def _read_ant(env_id: str, gym_kwargs: dict) -> tuple[mujoco.MjModel, AntOptions, np.ndarray, np.ndarray]:
    """Build gymnasium's env once: a copy of its compiled model, its options, ``init_qpos`` and ``init_qvel``."""
    from gymnasium.envs.mujoco.ant_v5 import AntEnv

    env = _make_env(env_id, gym_kwargs)
    try:
        raw = env.unwrapped
        if not isinstance(getattr(raw, "model", None), mujoco.MjModel):
            raise ParamError("env_id", f"{env_id!r} has no MuJoCo model")
        if type(raw) is not AntEnv:
            raise ParamError("env_id", f"{env_id!r} is {type(raw).__name__}; only Ant-v5's reward is modelled")
        opts = AntOptions(
            frame_skip=int(raw.frame_skip), forward_reward_weight=raw._forward_reward_weight,
            ctrl_cost_weight=raw._ctrl_cost_weight, contact_cost_weight=raw._contact_cost_weight,
            healthy_reward=raw._healthy_reward, terminate_when_unhealthy=bool(raw._terminate_when_unhealthy),
            healthy_z_range=tuple(raw._healthy_z_range), contact_force_range=tuple(raw._contact_force_range),
            main_body=raw.model.body(raw._main_body).id, reset_noise_scale=raw._reset_noise_scale,
            exclude_current_positions=bool(raw._exclude_current_positions_from_observation),
            include_cfrc_ext=bool(raw._include_cfrc_ext_in_observation),
            max_steps=check_max_steps(env.spec.max_episode_steps if env.spec else None))
        return copy.deepcopy(raw.model), opts, raw.init_qpos.copy(), raw.init_qvel.copy()
    finally:
        env.close()


class MujocoTask:
    """Ant-v5 as pure functions of a state vector: ``initial``, ``step``, ``observe`` and their batch forms.

    The task is built once from gymnasium (``gymnasium.make(env_id, **gym_kwargs)``); a new params value is
    applied by :meth:`set_params` (in place) or :meth:`with_params` (a new task), both of which copy three
    arrays from the kept base model and call ``mj_setConst``: no XML is parsed again. States are never
    modified; one ``MjData`` is reused as scratch, so a task is not thread-safe (use one per thread).
    """

    def __init__(self, env_id: str = "Ant-v5", params: MujocoParams | None = None, **gym_kwargs) -> None:
        self.env_id = env_id
        self._base, self.options, self._init_qpos, self._init_qvel = _read_ant(env_id, gym_kwargs)
        self._bind(params or MujocoParams())

    def _bind(self, params: MujocoParams) -> None:
        """Own a fresh copy of the base model with ``params`` applied, a scratch ``MjData`` and its views."""
        self._model = copy.deepcopy(self._base)
        self._data = mujoco.MjData(self._model)
        self._ctrl = self._data.ctrl
        self._main_xy = self._data.xpos[self.options.main_body, :2]
        self._cfrc = self._data.cfrc_ext.reshape(-1)
        self._torso = self._model.body("torso").id
        self._k = mujoco.mj_stateSize(self._model, PHYSICS_SPEC)
        self._qvel_end = 1 + self._model.nq + self._model.nv  # qpos and qvel are state[1:_qvel_end]
        self.set_params(params)

    def set_params(self, params: MujocoParams) -> None:
        """Apply ``params`` to this task's model in place (the base model's arrays, then the changes)."""
        if not isinstance(params, MujocoParams):
            raise ParamError("params", f"expected MujocoParams, got {type(params).__name__}")
        m, base = self._model, self._base
        m.body_mass[:] = base.body_mass
        m.body_mass[self._torso] = params.torso_mass
        m.opt.gravity[:] = base.opt.gravity
        m.opt.gravity[2] = -params.gravity
        m.geom_friction[:] = base.geom_friction
        m.geom_friction[:, 0] *= params.friction
        mujoco.mj_setConst(m, self._data)
        self.params = params

    def with_params(self, params: MujocoParams) -> MujocoTask:
        """A new task at ``params`` sharing this one's base model and options (gymnasium is not called)."""
        task = copy.copy(self)
        task._bind(params)
        return task

    # -- sizes -----------------------------------------------------------------------------------------------

    @property
    def model(self) -> mujoco.MjModel:
        """This task's model, params applied (read it; a change goes through :meth:`set_params`)."""
        return self._model

    @property
    def physics_size(self) -> int:
        """How many leading entries of a state are ``mj_getState(..., PHYSICS_SPEC)``."""
        return self._k

    @property
    def state_size(self) -> int:
        return self._k + 2 + self._cfrc.size

    @property
    def obs_dim(self) -> int:
        m, o = self._model, self.options
        return m.nq + m.nv - 2 * o.exclude_current_positions + 6 * (m.nbody - 1) * o.include_cfrc_ext

    @property
    def act_dim(self) -> int:
        return self._model.nu

    @property
    def low(self) -> np.ndarray:
        """The actuators' lower ctrl limits (gymnasium's action space; actions outside it are not clipped)."""
        return self._base.actuator_ctrlrange[:, 0].astype(np.float64)

    @property
    def high(self) -> np.ndarray:
        return self._base.actuator_ctrlrange[:, 1].astype(np.float64)

    @property
    def max_steps(self) -> int:
        return self.options.max_steps

    @property
    def dt(self) -> float:
        """Seconds per step: gymnasium's ``dt`` (``timestep * frame_skip``)."""
        return self._model.opt.timestep * self.options.frame_skip

    # -- pure functions ----------------------------------------------------------------------------------------

    def state_from_data(self, data: mujoco.MjData) -> np.ndarray:
        """The state of an ``MjData`` just reset or stepped as gymnasium does (e.g. ``env.unwrapped.data``)."""
        state = np.empty(self.state_size)
        self._capture(data, state)
        return state

    def _capture(self, data: mujoco.MjData, out: np.ndarray) -> None:
        k = self._k
        mujoco.mj_getState(self._model, data, out[:k], PHYSICS_SPEC)
        out[k:k + 2] = data.xpos[self.options.main_body, :2]
        out[k + 2:] = data.cfrc_ext.reshape(-1)

    def initial(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """A start state drawn as gymnasium's ``reset`` draws it (``reset(seed=s)`` ≡ ``initial(default_rng(s))``)."""
        rng = start_rng(rng)
        m, d, noise = self._model, self._data, self.options.reset_noise_scale
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._init_qpos + rng.uniform(low=-noise, high=noise, size=m.nq)
        d.qvel[:] = self._init_qvel + noise * rng.standard_normal(m.nv)
        mujoco.mj_forward(m, d)
        return self.state_from_data(d)

    def step(self, state: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """One env step from ``state``: ``(next_state, reward, terminated)``; ``state`` is not modified."""
        states = self._check_states(state, "state", single=True)
        actions = self._check_actions(action, None, "action")
        nxt, rewards, terminated = self._step_rows(states, actions, np.empty_like(states))
        return nxt[0], float(rewards[0]), bool(terminated[0])

    def step_batch(self, states: np.ndarray, actions: np.ndarray,
                   out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``step`` for each row (n candidate rollouts in lockstep): ``(next (n, state_size), rewards (n,),
        terminated (n,))``. ``out``, where given, receives next (it must not be ``states``)."""
        states = self._check_states(states, "states")
        actions = self._check_actions(actions, len(states), "actions")
        return self._step_rows(states, actions, np.empty_like(states) if out is None else out)

    def _step_rows(self, states: np.ndarray, actions: np.ndarray,
                   nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The physics of each row through the one scratch ``MjData``, as gymnasium's ``do_simulation``."""
        m, d, k, skip = self._model, self._data, self._k, self.options.frame_skip
        main_xy, cfrc, ctrl = self._main_xy, self._cfrc, self._ctrl
        for i in range(len(states)):
            mujoco.mj_setState(m, d, states[i, :k], PHYSICS_SPEC)
            ctrl[:] = actions[i]  # not clipped: MuJoCo clamps ctrl to ctrlrange, the ctrl cost sees the action
            mujoco.mj_step(m, d, nstep=skip)
            mujoco.mj_rnePostConstraint(m, d)  # cfrc_ext, which gymnasium computes after every step
            row = nxt[i]
            mujoco.mj_getState(m, d, row[:k], PHYSICS_SPEC)
            row[k:k + 2] = main_xy
            row[k + 2:] = cfrc
        rewards, terminated = self._rewards(states, actions, nxt)
        return nxt, rewards, terminated

    def _rewards(self, states: np.ndarray, actions: np.ndarray, nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ant-v5's ``_get_rew`` and termination for each row, with gymnasium's operations in its order (the
        float results are bit for bit gymnasium's; ``maximum``/``minimum`` is ``clip``, with less overhead)."""
        o, k = self.options, self._k
        (min_z, max_z), (lo, hi) = o.healthy_z_range, o.contact_force_range
        x_velocity = (nxt[:, k] - states[:, k]) / self.dt
        z = nxt[:, 3]  # qpos[2]
        healthy = np.isfinite(nxt[:, 1:self._qvel_end]).all(axis=1) & (min_z <= z) & (z <= max_z)
        rewards = x_velocity * o.forward_reward_weight + healthy * o.healthy_reward
        ctrl_cost = o.ctrl_cost_weight * np.square(actions).sum(axis=1)
        forces = np.minimum(np.maximum(nxt[:, k + 2:], lo), hi)
        contact_cost = o.contact_cost_weight * np.square(forces, out=forces).sum(axis=1)
        terminated = ~healthy if o.terminate_when_unhealthy else np.zeros(len(nxt), dtype=bool)
        return rewards - (ctrl_cost + contact_cost), terminated

    def observe(self, state: np.ndarray) -> np.ndarray:
        """gymnasium's observation of ``state`` (qpos without x, y; qvel; clipped ``cfrc_ext[1:]``)."""
        return self.observe_batch(self._check_states(state, "state", single=True))[0]

    def observe_batch(self, states: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``observe`` for each row: ``(n, obs_dim)``; ``out`` receives it where given."""
        states = self._check_states(states, "states")
        obs = np.empty((len(states), self.obs_dim)) if out is None else out
        o = self.options
        first = 1 + 2 * o.exclude_current_positions
        n_pv = self._qvel_end - first
        obs[:, :n_pv] = states[:, first:self._qvel_end]
        if o.include_cfrc_ext:
            forces = obs[:, n_pv:]
            np.maximum(states[:, self._k + 2 + 6:], o.contact_force_range[0], out=forces)  # cfrc_ext[1:]
            np.minimum(forces, o.contact_force_range[1], out=forces)
        return obs

    # -- input checks ------------------------------------------------------------------------------------------

    def _check_states(self, states: np.ndarray, field: str, single: bool = False) -> np.ndarray:
        """``states`` as a C-contiguous float64 (n, state_size) array (a single state: n = 1), else ParamError."""
        arr = np.ascontiguousarray(states, dtype=np.float64)
        want = (self.state_size,) if single else (len(arr) if arr.ndim else 0, self.state_size)
        if arr.shape != want:
            raise ParamError(field, f"expected shape {want}, got {arr.shape}")
        return arr.reshape(1, -1) if single else arr

    def _check_actions(self, actions: np.ndarray, n: int | None, field: str) -> np.ndarray:
        """``actions`` as an (n, act_dim) float array (n None: one action of act_dim numbers), else ParamError.
        A float dtype is kept as given: gymnasium computes the ctrl cost in the action's own dtype."""
        arr = np.asarray(actions)
        if not np.issubdtype(arr.dtype, np.floating):
            arr = arr.astype(np.float64)
        want = (self.act_dim,) if n is None else (n, self.act_dim)
        if arr.shape != want:
            raise ParamError(field, f"expected shape {want}, got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ParamError(field, "contains a non-finite number")
        return arr.reshape(1, -1) if n is None else arr
