"""The planning world and :class:`LunarLanderModel`: a snapshot restored into a private Box2D world, one
gymnasium step rewritten operation for operation, and a snapshot again."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agent.models.base import start_rng
from agent.models.lunarlander.box2d_memory import (
    FixtureIndex,
    _box2d,
    _parse_contact,
    _write_manifold,
    check_layout,
    contact_addresses,
    read_contact_order,
    read_contacts,
)
from agent.models.lunarlander.params import (
    _ACTIONS,
    _GROUND_CLEARANCE,
    CHUNKS,
    FPS,
    MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y_LOCATION,
    MAX_STEPS,
    N_ACTIONS,
    SCALE,
    SIDE_ENGINE_AWAY,
    SIDE_ENGINE_HEIGHT,
    SIDE_ENGINE_POWER,
    LunarLanderParams,
    LunarLanderState,
    W,
)
from agent.models.lunarlander.shared import EnvReader, _obs_list, canonicalize, observation, read_bodies, update_sleep

# ---------------------------------------------------------------------------------------------
# The planning world


def _make_listener(lander: Any, legs: tuple[Any, Any], events: _Events) -> Any:
    Box2D = _box2d()

    class Listener(Box2D.b2ContactListener):
        """gymnasium's ``ContactDetector``, writing to ``hit`` and ``flags`` instead of the env."""

        def __init__(self) -> None:
            Box2D.b2ContactListener.__init__(self)
            self.lander, self.leg0, self.leg1 = lander, legs[0], legs[1]
            self.ev = events

        def BeginContact(self, contact: Any) -> None:  # noqa: N802 (Box2D's name)
            fa, fb = contact.fixtureA, contact.fixtureB
            a, b = fa.body, fb.body
            if a == self.lander or b == self.lander:
                self.ev.hit = True
            elif a == self.leg0 or b == self.leg0 or a == self.leg1 or b == self.leg1:
                self.ev.log.append((int(fa.this), int(fb.this), True))

        def EndContact(self, contact: Any) -> None:  # noqa: N802 (Box2D's name)
            fa, fb = contact.fixtureA, contact.fixtureB
            a, b = fa.body, fb.body
            if a == self.leg0 or b == self.leg0 or a == self.leg1 or b == self.leg1:
                self.ev.log.append((int(fa.this), int(fb.this), False))

    return Listener()


class _Events:
    """What the listener saw during one step (a plain object: SWIG attribute access is slow)."""

    __slots__ = ("hit", "flags", "log", "gone", "order")

    def __init__(self) -> None:
        self.hit = False
        self.flags = (False, False)
        self.log: list[tuple[int, int, bool]] = []  # leg begin/end events: (fixture A, fixture B, begin)
        self.gone: list[int] = []  # legs whose touching contacts vanished before the step
        self.order: tuple[tuple[int, int], ...] = ()  # the snapshot's contact order

    def leg_flags(self, index: FixtureIndex) -> tuple[bool, bool]:
        """gymnasium's flags after the step: the last begin/end event of each leg wins.

        The world reports the events of a step's first phase (``b2ContactManager::Collide``) in
        the order of its contact list, which the planning world's fresh contacts do not have; so
        that phase's events are re-sorted by the snapshot's ``contact_order`` (contacts it does
        not list are newer, hence first). A contact reported a second time belongs to the second
        phase (time of impact), whose events are applied as reported.
        """
        flags = list(self.flags)
        for leg in self.gone:
            flags[leg] = False
        if not self.log:
            return (flags[0], flags[1])
        rank = {pair: i for i, pair in enumerate(self.order)}
        seen: set[tuple[int, int]] = set()
        first: list[tuple[int, int, bool]] = []
        later: list[tuple[int, bool]] = []
        for fa, fb, begin in self.log:
            pair = index.pair(fa, fb)
            if pair is None or pair[0] == 0:
                continue
            if later or pair in seen:
                later.append((pair[0] - 1, begin))
            else:
                first.append((rank.get(pair, -1), pair[0] - 1, begin))
            seen.add(pair)
        first.sort(key=lambda e: e[0])  # stable: unlisted (newest) contacts keep Box2D's order
        for _, leg, begin in first:
            flags[leg] = begin
        for leg, begin in later:
            flags[leg] = begin
        return (flags[0], flags[1])


class _Planner:
    """A gymnasium LunarLander used only as a Box2D world to restore snapshots into."""

    def __init__(self, params: LunarLanderParams) -> None:
        from gymnasium.envs.box2d.lunar_lander import LunarLander

        check_layout()
        self.params = params
        self.env = LunarLander(enable_wind=True, gravity=params.gravity)
        self.env.wind_power = params.wind_power
        self.env.turbulence_power = params.turbulence_power
        self.reset(0)

    def reset(self, seed: int) -> LunarLanderState:
        """gymnasium's reset (terrain, initial push, first step) with ``seed``; its snapshot."""
        env = self.env
        env.reset(seed=int(seed))
        canonicalize(env.lander)
        reader = EnvReader(env)
        sleep, _ = update_sleep((0.0, 0.0, 0.0), read_bodies(reader.views))
        state = reader.state(sleep, 0)
        world = env.world
        world.SetAllowSleeping(False)  # sleep is emulated (update_sleep); the attribute is not wired
        world.gravity = (0.0, self.params.gravity)
        self.world = world
        self.lander = env.lander
        self.legs = (env.legs[0], env.legs[1])
        self.bodies = reader.bodies
        self.views = reader.views
        self.joints = reader.joints
        self.index = reader.index
        self.contact_manager = reader.contact_manager
        self.events = _Events()
        self.listener = _make_listener(env.lander, self.legs, self.events)
        world.contactListener = self.listener
        self.terrain = reader.terrain
        self.clearance = max(self.terrain) + _GROUND_CLEARANCE
        return state

    def set_terrain(self, terrain: tuple[float, ...]) -> None:
        """Rebuild the moon with ``terrain`` heights, exactly as gymnasium's reset builds it."""
        Box2D = _box2d()
        env, world = self.env, self.world
        world.DestroyBody(env.moon)
        moon = world.CreateStaticBody(shapes=Box2D.b2EdgeShape(vertices=[(0, 0), (W, 0)]))
        chunk_x = [W / (CHUNKS - 1) * i for i in range(CHUNKS)]
        for i in range(CHUNKS - 1):
            p1 = (chunk_x[i], terrain[i])
            p2 = (chunk_x[i + 1], terrain[i + 1])
            moon.CreateEdgeFixture(vertices=[p1, p2], density=0, friction=0.1)
        env.moon = moon
        self.index = FixtureIndex(self.bodies, moon)
        self.terrain = terrain
        self.clearance = max(terrain) + _GROUND_CLEARANCE

    def restore(self, state: LunarLanderState) -> None:
        if state.terrain is not self.terrain and state.terrain != self.terrain:
            self.set_terrain(state.terrain)
        near = False
        for b, view, (x, y, a, vx, vy, w) in zip(self.bodies, self.views, state.bodies, strict=True):
            b.transform = ((x, y), a)
            view.write_velocity(vx, vy, w)
            near = near or y < self.clearance
        self.joints[0].write(state.joints[0])
        self.joints[1].write(state.joints[1])
        world = self.world
        if near or world.contactCount:
            # Fresh proxies (same ids every time: destroyed in reverse order) and fresh contacts,
            # then the snapshot's warm-start impulses, so the step depends on the snapshot only.
            # The listener is detached meanwhile: destroying touching contacts reports their end.
            world.contactListener = None
            for b in reversed(self.bodies):
                b.active = False
            for b in self.bodies:
                b.active = True
            world.contactListener = self.listener
            self.contact_manager.FindNewContacts()
        ev = self.events
        ev.hit = False
        ev.flags = state.ground_contact
        ev.log = []
        ev.gone = []
        ev.order = state.contact_order
        if state.contacts:
            old = {(bi, ei): pts for bi, ei, pts in state.contacts}
            for c in contact_addresses(self.contact_manager):
                cflags, _, fa, fb, _ = _parse_contact(c)
                pts = old.pop(self.index.pair(fa, fb), None)
                if pts:
                    _write_manifold(c, cflags, pts)
            # Touching in the world but no longer overlapping: the world ends them (first, as
            # their contacts are old).
            ev.gone = [bi - 1 for bi, _ in old if bi > 0]

    def leg_contacts(self) -> tuple[bool, bool]:
        return self.events.leg_flags(self.index)

    def contact_order(self, before: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
        """The world's contact order after this step, evolved from ``before`` as Box2D would:
        surviving contacts keep their order, contacts new this step go in front."""
        now = read_contact_order(self.world, self.contact_manager, self.index)
        if not before:
            return now
        old = set(before)
        alive = set(now)
        return tuple(p for p in now if p not in old) + tuple(p for p in before if p in alive)


class LunarLanderModel:
    """A :class:`~agent.models.base.Model` of LunarLander bound to one params value.

    Not thread-safe: every model owns one planning world; use one model per thread or process.
    """

    name = "lunarlander"
    n_actions = N_ACTIONS
    max_steps = MAX_STEPS

    def __init__(self, params: LunarLanderParams | None = None) -> None:
        self.params = params if params is not None else LunarLanderParams()
        self._p = _Planner(self.params)

    def __reduce__(self) -> tuple[Any, tuple[LunarLanderParams]]:
        """Pickles as its params (the planning world is rebuilt on the other side)."""
        return (type(self), (self.params,))

    def initial_from_seed(self, seed: int) -> LunarLanderState:
        """The state gymnasium's ``reset(seed=seed)`` produces (terrain included)."""
        return self._p.reset(seed)

    def initial(self, rng: np.random.Generator | None) -> LunarLanderState:
        return self.initial_from_seed(int(start_rng(rng).integers(0, 2**31 - 1)))

    def step(
        self, state: LunarLanderState, action: int, rng: np.random.Generator
    ) -> tuple[LunarLanderState, float, bool]:
        """One gymnasium step from ``state``; the engine dispersion is drawn from ``rng``.

        Truncation at :data:`MAX_STEPS` is not termination: ``state.t`` counts steps and the
        caller stops at ``max_steps``.
        """
        if action not in _ACTIONS:
            raise ValueError(f"action must be one of {_ACTIONS}, got {action!r}")
        params = self.params
        p = self._p
        p.restore(state)
        lander = p.lander
        wind_idx, torque_idx = state.wind_idx, state.torque_idx

        # --- gymnasium LunarLander.step, operation for operation -------------------------
        if not (state.ground_contact[0] or state.ground_contact[1]):
            wind_mag = math.tanh(math.sin(0.02 * wind_idx) + (math.sin(math.pi * 0.01 * wind_idx))) * params.wind_power
            wind_idx += 1
            lander.ApplyForceToCenter((wind_mag, 0.0), True)
            torque_mag = (
                math.tanh(math.sin(0.02 * torque_idx) + (math.sin(math.pi * 0.01 * torque_idx)))
                * params.turbulence_power
            )
            torque_idx += 1
            lander.ApplyTorque(torque_mag, True)

        angle = state.bodies[0][2]
        tip = (math.sin(angle), math.cos(angle))
        side = (-tip[1], tip[0])
        # == [rng.uniform(-1.0, +1.0) / SCALE for _ in range(2)] (numpy's uniform is low + range * u)
        dispersion = [(-1.0 + 2.0 * u) / SCALE for u in rng.random(2).tolist()]
        lx, ly = state.bodies[0][0], state.bodies[0][1]

        m_power = 0.0
        if action == 2:
            m_power = 1.0
            ox = tip[0] * (MAIN_ENGINE_Y_LOCATION / SCALE + 2 * dispersion[0]) + side[0] * dispersion[1]
            oy = -tip[1] * (MAIN_ENGINE_Y_LOCATION / SCALE + 2 * dispersion[0]) - side[1] * dispersion[1]
            impulse_pos = (lx + ox, ly + oy)
            lander.ApplyLinearImpulse(
                (-ox * MAIN_ENGINE_POWER * m_power, -oy * MAIN_ENGINE_POWER * m_power), impulse_pos, True
            )

        s_power = 0.0
        if action == 1 or action == 3:
            direction = action - 2
            s_power = 1.0
            ox = tip[0] * dispersion[0] + side[0] * (3 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE)
            oy = -tip[1] * dispersion[0] - side[1] * (3 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE)
            impulse_pos = (lx + ox - tip[0] * 17 / SCALE, ly + oy + tip[1] * SIDE_ENGINE_HEIGHT / SCALE)
            lander.ApplyLinearImpulse(
                (-ox * SIDE_ENGINE_POWER * s_power, -oy * SIDE_ENGINE_POWER * s_power), impulse_pos, True
            )

        p.world.Step(1.0 / FPS, 6 * 30, 2 * 30)
        # ----------------------------------------------------------------------------------
        # (No canonicalize here: the snapshot keeps the origin, and the next restore derives
        # the same centre of mass from it as the world's canonicalize does.)

        bodies = read_bodies(p.views)
        contact = p.leg_contacts()
        game_over = state.game_over or p.events.hit
        sleep_time, asleep = update_sleep(state.sleep_time, bodies)
        awake = (True, True, True)
        if asleep:  # b2Body::SetAwake(false) on the whole island
            bodies = tuple((x, y, a, 0.0, 0.0, 0.0) for x, y, a, _, _, _ in bodies)
            sleep_time = (0.0, 0.0, 0.0)
            awake = (False, False, False)

        s = _obs_list(bodies[0], contact)
        shaping = (
            -100 * math.sqrt(s[0] * s[0] + s[1] * s[1])
            - 100 * math.sqrt(s[2] * s[2] + s[3] * s[3])
            - 100 * abs(s[4])
            + 10 * s[6]
            + 10 * s[7]
        )
        reward = 0.0
        if state.prev_shaping is not None:
            reward = shaping - state.prev_shaping
        reward -= m_power * 0.30
        reward -= s_power * 0.03
        terminated = False
        if game_over or abs(s[0]) >= 1.0:
            terminated = True
            reward = -100.0
        if asleep:
            terminated = True
            reward = +100.0

        nxt = LunarLanderState(
            bodies=bodies,
            joints=(p.joints[0].read(), p.joints[1].read()),
            contacts=read_contacts(p.world, p.contact_manager, p.index),
            contact_order=p.contact_order(state.contact_order),
            awake=awake,
            sleep_time=sleep_time,
            ground_contact=contact,
            game_over=game_over,
            prev_shaping=shaping,
            wind_idx=wind_idx,
            torque_idx=torque_idx,
            t=state.t + 1,
            terrain=state.terrain,
        )
        return nxt, float(reward), terminated

    def key(self, state: LunarLanderState) -> tuple:
        """Everything but the terrain (constant within an episode)."""
        return state[:-1]

    def state_vector(self, state: LunarLanderState) -> np.ndarray:
        return observation(state)


__all__ = ["LunarLanderModel"]
