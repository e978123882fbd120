"""LunarLander (gymnasium ``LunarLander-v3``, discrete, ``enable_wind=True``) as a generative model.

Box2D cannot be copied (``copy.deepcopy`` / pickle of the env give an un-reset env), so the model
keeps one private *planning world* (a gymnasium ``LunarLander`` used as a Box2D world) and, for
every :meth:`LunarLanderModel.step`, restores an immutable snapshot into it, steps once and
snapshots again. The step is gymnasium's ``LunarLander.step`` rewritten operation for operation
(same float expressions, same Box2D calls in the same order).

A snapshot (:class:`LunarLanderState`) holds: for the lander and both legs the Box2D origin,
angle, linear and angular velocity (float32 values, restored exactly); the legs' joint solver
state and the touching contacts' manifolds (warm-start impulses, see below); the awake flags and
Box2D's sleep timers (emulated); the legs' ``ground_contact`` flags; ``game_over``;
``prev_shaping``; ``wind_idx`` / ``torque_idx``; the step count; and the terrain (the 11 heights
of the moon's surface drawn at reset), so one model plans for any episode's terrain.

Box2D state that a naive snapshot misses, and how it is restored:

* **Warm starting.** Box2D starts each step's joint and contact solvers from last step's
  impulses. Turning warm starting off is not an option: without it the legs' motors cannot hold
  the lander and every landing ends in a crash (measured: 0 of 20 heuristic landings succeed,
  18 of 20 with it on). pybox2d does not expose these impulses, so they are read and written
  through ctypes at offsets that :func:`check_layout` verifies against the Python API on a small
  scene before first use (another build raises instead of replaying wrongly): the revolute
  joints' impulse and limit state, and each touching contact's manifold (point ids, normal and
  tangent impulses) and touching flag.
* **Centre of mass.** Box2D integrates the centre of mass and derives the origin; a restore can
  only set the origin. The world calls :func:`canonicalize` after each step (an ulp at most, in
  about 1% of steps) so that every world state is exactly restorable.
* **Contacts.** Near the ground each restore re-creates the bodies' broad-phase proxies and runs
  ``FindNewContacts``, then gives the contacts that touched in the snapshot their old manifold
  (warm-start impulses) and touching flag, so warm starting and begin/end events match the world.
  gymnasium's leg flags follow the last event of each leg (a leg sliding from one terrain segment
  onto the next is flagged by whichever of its end and begin comes last, gymnasium's two-segment
  quirk); Box2D reports them in its contact-list order, which the snapshot records
  (``contact_order``) and the model re-sorts the planning world's events by. Not reproduced: the
  order of a leg's contacts inside Box2D's island, which sets the solver's Gauss-Seidel order
  when a leg touches two segments at once, and which non-touching contacts exist (fat AABBs).
  After touchdown, replays are therefore exact most of the time and otherwise close (see
  docs/lunarlander.md for the measured errors).
* **Sleep.** A body that rests for 0.5 s falls asleep, which ends the episode with +100. Box2D's
  sleep timers are not exposed, so both sides emulate them (:func:`update_sleep`, float32 as in
  ``b2Island::Solve``); the planning world has sleeping disabled and the model puts the island to
  sleep itself (velocities zeroed, awake cleared). Box2D additionally requires that the position
  solver converged; the emulation assumes it did.

Noise semantics: gymnasium's step draws two uniforms (the engine dispersion) from
``env.np_random`` every step, whatever the action. The model draws the same two uniforms, in the
same order, from the ``rng`` passed to :meth:`LunarLanderModel.step`; a snapshot does **not** carry
the world's RNG state, so the search cannot know the world's future noise. To test equivalence the
world's noise stream is replaced by a seeded generator (``LunarLanderWorld.set_noise_rng``) and the
model is given an identically seeded one: both then consume the same stream draw for draw.
"""

from __future__ import annotations

import ctypes
import math
import struct
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from agent.models.base import ParamError, check_real

# Constants of gymnasium's lunar_lander.py (gymnasium 1.4.0).
FPS = 50
SCALE = 30.0
MAIN_ENGINE_POWER = 13.0
SIDE_ENGINE_POWER = 0.6
LEG_DOWN = 18
SIDE_ENGINE_HEIGHT = 14
SIDE_ENGINE_AWAY = 12
MAIN_ENGINE_Y_LOCATION = 4
VIEWPORT_W = 600
VIEWPORT_H = 400
W = VIEWPORT_W / SCALE
H = VIEWPORT_H / SCALE
HELIPAD_Y = H / 4
CHUNKS = 11

#: Episode length of ``LunarLander-v3`` (its registered ``max_episode_steps``).
MAX_STEPS = 1000
N_ACTIONS = 4
_ACTIONS = (0, 1, 2, 3)

# Box2D's sleep constants, as float32 (b2Settings.h, b2Island.cpp).
_F32 = np.float32
_DT = _F32(1.0 / FPS)
_LIN_TOL_SQR = _F32(0.01) * _F32(0.01)
_ANG_TOL_SQR = _F32(2.0 / 180.0 * math.pi) * _F32(2.0 / 180.0 * math.pi)
_TIME_TO_SLEEP = _F32(0.5)

# Conservative reach of each body below its origin (m) plus the broad-phase margin: above this
# height over the highest terrain point no proxy of the lander can overlap the moon.
_GROUND_CLEARANCE = 2.0

WIND_POWER_MAX = 50.0
TURBULENCE_POWER_MAX = 5.0
GRAVITY_MIN = -12.0


def _check_open(field: str, value: Any, lo: float, hi: float) -> float:
    """``value`` as a finite float strictly inside (lo, hi), else :class:`ParamError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParamError(field, f"expected a number, got {value!r}") from None
    if not (math.isfinite(v) and lo < v < hi):
        raise ParamError(field, f"{value!r} is outside the accepted range ({lo}, {hi})")
    return v


@dataclass(frozen=True)
class LunarLanderParams:
    """The world's changeable physics.

    ``wind_power`` in [0, 50] N: gymnasium recommends 0..20 (the paper's settings are 0, 10, 15,
    20) and only warns beyond; up to 50 N (about the lander's weight) is accepted for stress tests.
    ``turbulence_power`` in [0, 5] N·m: gymnasium recommends 0..2 and warns beyond.
    ``gravity`` in (-12, 0) m/s²: gymnasium asserts exactly this range.
    """

    wind_power: float = 0.0
    turbulence_power: float = 0.0
    gravity: float = -10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "wind_power", check_real("wind_power", self.wind_power, 0.0, WIND_POWER_MAX))
        object.__setattr__(
            self,
            "turbulence_power",
            check_real("turbulence_power", self.turbulence_power, 0.0, TURBULENCE_POWER_MAX),
        )
        object.__setattr__(self, "gravity", _check_open("gravity", self.gravity, GRAVITY_MIN, 0.0))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class LunarLanderState(NamedTuple):
    """An immutable snapshot of an episode (see the module docstring for what is where).

    Bodies are indexed 0 = lander, 1 and 2 = gymnasium's ``legs[0]`` and ``legs[1]`` (observation
    entries 6 and 7); terrain edges by their index in the moon body's fixture list.
    """

    bodies: tuple[tuple[float, float, float, float, float, float], ...]  # (x, y, angle, vx, vy, omega)
    joints: tuple[tuple[float, float, float, float, int], ...]  # per leg: impulse x, y, limit; motor; state
    contacts: tuple[tuple[int, int, tuple[tuple[int, float, float], ...]], ...]  # (body, edge, points)
    contact_order: tuple[tuple[int, int], ...]  # (body, edge) of every contact, newest first
    awake: tuple[bool, bool, bool]
    sleep_time: tuple[float, float, float]  # Box2D's sleep timers (emulated), float32 values
    ground_contact: tuple[bool, bool]
    game_over: bool
    prev_shaping: float | None
    wind_idx: int
    torque_idx: int
    t: int
    terrain: tuple[float, ...]  # the CHUNKS smoothed heights of the moon's surface


# ---------------------------------------------------------------------------------------------
# Box2D solver state that pybox2d does not expose, read and written through ctypes.
#
# Offsets into Box2D 2.3's structs as pybox2d 2.3.10 builds them on 64-bit platforms. They are
# checked against values the Python API does expose before first use (check_layout); another
# build raises RuntimeError instead of replaying wrongly.

_J_IMPULSE = 144  # b2RevoluteJoint::m_impulse (b2Vec3), then m_motorImpulse (float32)
_J_MAX_TORQUE = 164
_J_MOTOR_SPEED = 168
_J_LOWER = 180
_J_UPPER = 184
_J_LIMIT_STATE = 284  # b2LimitState (int)
_M_POINT = 20  # sizeof(b2ManifoldPoint): localPoint, normalImpulse +8, tangentImpulse +12, id.key +16
_M_POINT_COUNT = 60  # b2Manifold::pointCount
_C_FLAGS = 8  # b2Contact::m_flags (uint32)
_C_NEXT = 24  # b2Contact::m_next
_C_FIX_A = 96  # b2Contact::m_fixtureA, then m_fixtureB
_C_FIX_B = 104
_C_MANIFOLD = 120  # b2Contact::m_manifold
_B_XF = 12  # b2Body::m_xf; 16 floats from here: p, q, sweep (localCenter, c0, c, a0, a, alpha0), v, w
_BODY = struct.Struct("<16f")
_B_VEL = 52  # m_linearVelocity, m_angularVelocity, relative to _B_XF
_VEL = struct.Struct("<3f")
_C_TOUCHING = 0x0002  # b2Contact::e_touchingFlag
# One b2Contact up to its manifold's pointCount: m_flags, m_next, m_fixtureA, m_fixtureB, then per
# manifold point (normalImpulse, tangentImpulse, id.key), then pointCount.
_CONTACT = struct.Struct("<8xI12xQ64xQQ8x8xffI8xffI20xi")
_POINTS = struct.Struct("<8xffI8xffI")  # b2Manifold::points[2], written at _C_MANIFOLD

_layout_checked = False


def _f32_at(addr: int) -> float:
    return ctypes.c_float.from_address(addr).value


def check_layout() -> None:
    """Verify the ctypes offsets on a small Box2D scene (once per process)."""
    global _layout_checked
    if _layout_checked:
        return
    Box2D = _box2d()
    world = Box2D.b2World(gravity=(0, -10))
    world.CreateStaticBody(shapes=Box2D.b2EdgeShape(vertices=[(-5, 0), (5, 0)]))
    box = world.CreateDynamicBody(
        position=(0, 0.49), fixtures=Box2D.b2FixtureDef(shape=Box2D.b2PolygonShape(box=(0.5, 0.5)), density=1.0)
    )
    world.CreateDynamicBody(  # hovers just above the ground: a contact that does not touch
        position=(3, 0.55),
        fixtures=Box2D.b2FixtureDef(shape=Box2D.b2PolygonShape(box=(0.5, 0.5)), density=1.0),
        gravityScale=0.0,
    )
    arm = world.CreateDynamicBody(
        position=(0.3, 0.9),
        fixtures=Box2D.b2FixtureDef(
            shape=Box2D.b2PolygonShape(box=(0.05, 0.2, (0.0, 0.1), 0.0)), density=1.0, maskBits=0
        ),
    )
    joint = world.CreateRevoluteJoint(
        bodyA=box,
        bodyB=arm,
        localAnchorA=(0.3, 0.5),
        localAnchorB=(0, -0.1),
        enableMotor=True,
        enableLimit=True,
        maxMotorTorque=3.25,
        motorSpeed=0.75,
        lowerAngle=-0.125,
        upperAngle=0.375,
    )
    for _ in range(3):
        world.Step(1.0 / FPS, 6 * 30, 2 * 30)
    a = int(joint.this)
    rf = joint.GetReactionForce(1.0)
    f = _BODY.unpack_from((ctypes.c_char * _BODY.size).from_address(int(arm.this) + _B_XF))
    p, v, c, lc = arm.position, arm.linearVelocity, arm.worldCenter, arm.localCenter
    ok = (f[0], f[1], f[11], f[13], f[14], f[15]) == (p.x, p.y, arm.angle, v.x, v.y, arm.angularVelocity)
    ok = ok and (f[8], f[9], f[4], f[5]) == (c.x, c.y, lc.x, lc.y) and lc.y != 0.0 and arm.angularVelocity != 0.0
    ok = ok and (
        _f32_at(a + _J_MAX_TORQUE) == 3.25
        and _f32_at(a + _J_MOTOR_SPEED) == 0.75
        and _f32_at(a + _J_LOWER) == -0.125
        and _f32_at(a + _J_UPPER) == 0.375
        and _f32_at(a + _J_IMPULSE) == rf.x
        and _f32_at(a + _J_IMPULSE + 4) == rf.y
        and _f32_at(a + _J_IMPULSE + 8) == joint.GetReactionTorque(1.0)
        and _f32_at(a + _J_IMPULSE + 12) == joint.GetMotorTorque(1.0)
        and ctypes.c_int.from_address(a + _J_LIMIT_STATE).value in (0, 1, 2, 3)
        and (rf.x, rf.y) != (0.0, 0.0)
    )
    touching = [c for c in world.contacts if c.manifold.pointCount > 0]
    ok = ok and bool(touching) and len(touching) < world.contactCount
    ok = ok and sorted(contact_addresses(world.contactManager)) == sorted(int(c.this) for c in world.contacts)
    for c in world.contacts:
        a = int(c.this)
        flags = ctypes.c_uint32.from_address(a + _C_FLAGS).value
        ok = ok and bool(flags & _C_TOUCHING) == c.touching == (c.manifold.pointCount > 0)
        ok = ok and int(c.manifold.this) == a + _C_MANIFOLD
        ok = ok and ctypes.c_void_p.from_address(a + _C_FIX_A).value == int(c.fixtureA.this)
        ok = ok and ctypes.c_void_p.from_address(a + _C_FIX_B).value == int(c.fixtureB.this)
    for c in world.contacts:
        flags, _, fa, fb, pts = _parse_contact(int(c.this))
        m = c.manifold
        ok = ok and (fa, fb) == (int(c.fixtureA.this), int(c.fixtureB.this))
        ok = ok and pts == tuple((mp.id.key, mp.normalImpulse, mp.tangentImpulse) for mp in m.points)
        ok = ok and bool(flags & _C_TOUCHING) == c.touching
    for c in touching:
        m = c.manifold
        base = int(m.this)
        ok = ok and ctypes.c_int.from_address(base + _M_POINT_COUNT).value == m.pointCount
        for j, mp in enumerate(m.points):
            ok = ok and (
                _f32_at(base + j * _M_POINT + 8) == mp.normalImpulse
                and _f32_at(base + j * _M_POINT + 12) == mp.tangentImpulse
                and ctypes.c_uint32.from_address(base + j * _M_POINT + 16).value == mp.id.key
                and mp.normalImpulse != 0.0
            )
    if not ok:
        raise RuntimeError(
            "this Box2D build lays out b2RevoluteJoint / b2Manifold differently from pybox2d 2.3.10 "
            "(64-bit); the LunarLander model cannot restore its solver state"
        )
    _layout_checked = True


class BodyView:
    """Reads a body's origin, angle and velocities in one go; writes its velocities.

    Writing the velocities directly (not through ``SetLinearVelocity``) skips the wake-up, which
    is safe in the planning world because its bodies never sleep.
    """

    __slots__ = ("buf",)

    def __init__(self, body: Any) -> None:
        self.buf = (ctypes.c_char * _BODY.size).from_address(int(body.this) + _B_XF)

    def read(self) -> tuple[float, float, float, float, float, float]:
        f = _BODY.unpack_from(self.buf)
        return (f[0], f[1], f[11], f[13], f[14], f[15])

    def write_velocity(self, vx: float, vy: float, w: float) -> None:
        _VEL.pack_into(self.buf, _B_VEL, vx, vy, w)


class JointView:
    """The warm-start state of one revolute joint: impulse (x, y, limit), motor impulse, limit state."""

    __slots__ = ("imp", "lim")

    def __init__(self, joint: Any) -> None:
        a = int(joint.this)
        self.imp = (ctypes.c_float * 4).from_address(a + _J_IMPULSE)
        self.lim = ctypes.c_int.from_address(a + _J_LIMIT_STATE)

    def read(self) -> tuple[float, float, float, float, int]:
        i = self.imp
        return (i[0], i[1], i[2], i[3], self.lim.value)

    def write(self, v: tuple[float, float, float, float, int]) -> None:
        self.imp[:] = v[:4]
        self.lim.value = v[4]


class FixtureIndex:
    """Names the fixtures that can touch: the three bodies (0, 1, 2) and the moon's edges (index)."""

    def __init__(self, bodies: tuple[Any, ...], moon: Any) -> None:
        self.body = {int(f.this): i for i, b in enumerate(bodies) for f in b.fixtures}
        self.edge = {int(f.this): i for i, f in enumerate(moon.fixtures)}

    def pair(self, a: int, b: int) -> tuple[int, int] | None:
        """(body, edge) of a contact between the fixtures at addresses ``a`` and ``b``, or None."""
        if a in self.edge and b in self.body:
            return (self.body[b], self.edge[a])
        if b in self.edge and a in self.body:
            return (self.body[a], self.edge[b])
        return None


ContactRecord = tuple[int, int, tuple[tuple[int, float, float], ...]]


def contact_addresses(contact_manager: Any) -> list[int]:
    """Addresses of the world's contacts, in Box2D's list order (walked without SWIG wrappers)."""
    head = contact_manager.contactList
    out = []
    a = int(head.this) if head is not None else 0
    while a:
        out.append(a)
        a = ctypes.c_void_p.from_address(a + _C_NEXT).value or 0
    return out


def _parse_contact(addr: int) -> tuple[int, int, int, int, tuple[tuple[int, float, float], ...]]:
    """(flags, next, fixtureA, fixtureB, ((id key, normal, tangent) per manifold point))."""
    flags, nxt, fa, fb, n0, t0, k0, n1, t1, k1, count = _CONTACT.unpack(ctypes.string_at(addr, _CONTACT.size))
    pts = () if count == 0 else ((k0, n0, t0),) if count == 1 else ((k0, n0, t0), (k1, n1, t1))
    return flags, nxt, fa, fb, pts


def read_contacts(world: Any, contact_manager: Any, index: FixtureIndex) -> tuple[ContactRecord, ...]:
    """Warm-start data of every touching contact: (body, edge, ((id key, normal, tangent), ...)).

    Sorted, so equal physical states give equal snapshots whatever the contact-list order.
    """
    if not world.contactCount:
        return ()
    out = []
    for c in contact_addresses(contact_manager):
        _, _, fa, fb, pts = _parse_contact(c)
        if pts:
            pair = index.pair(fa, fb)
            if pair is not None:
                out.append((pair[0], pair[1], pts))
    out.sort()
    return tuple(out)


def read_contact_order(world: Any, contact_manager: Any, index: FixtureIndex) -> tuple[tuple[int, int], ...]:
    """(body, edge) of every contact, in Box2D's list order (newest first), touching or not.

    Box2D reports a step's begin/end events in this order; it depends on the world's history.
    """
    if not world.contactCount:
        return ()
    out = []
    for c in contact_addresses(contact_manager):
        _, _, fa, fb, _ = _parse_contact(c)
        pair = index.pair(fa, fb)
        if pair is not None:
            out.append(pair)
    return tuple(out)


def _write_manifold(contact: int, flags: int, pts: tuple[tuple[int, float, float], ...]) -> None:
    """Make a fresh contact the one the snapshot's world had: touching, with manifold ``pts``.

    ``b2Contact::Update`` then warm-starts from these impulses (it reads only the old points'
    ids and impulses) and reports begin/end events relative to "was touching", as in the world.
    """
    ctypes.c_uint32.from_address(contact + _C_FLAGS).value = flags | _C_TOUCHING
    (k0, n0, t0), (k1, n1, t1) = pts[0], pts[1] if len(pts) > 1 else (0, 0.0, 0.0)
    ctypes.memmove(contact + _C_MANIFOLD, _POINTS.pack(n0, t0, k0, n1, t1, k1), _POINTS.size)
    ctypes.c_int.from_address(contact + _C_MANIFOLD + _M_POINT_COUNT).value = len(pts)


# ---------------------------------------------------------------------------------------------
# Pieces shared with the world (agent.worlds.lunarlander)


def read_bodies(views: tuple[BodyView, ...]) -> tuple[tuple[float, float, float, float, float, float], ...]:
    """Position, angle and velocities of each body, as Python floats (float32 values)."""
    return tuple(v.read() for v in views)


def canonicalize(lander: Any) -> None:
    """Re-set the lander's transform so its centre of mass is what a restore will compute.

    Box2D integrates the centre of mass ``c`` and derives the origin ``p = c - R(angle) * lc``
    (float32). A restore can only call ``SetTransform(p, angle)``, which recomputes
    ``c = R(angle) * lc + p``; when the float32 rounding hits a tie (about 1% of steps) that
    is one ulp off the integrated ``c`` and some ``c`` are unreachable from any ``p``. The world
    calls this after every step, which moves ``c`` to the restorable value (an ulp at most), so
    its snapshots restore bit-exactly. (The model needs no such call: its snapshots keep ``p``,
    and every restore derives ``c`` from it.)
    """
    lander.transform = (lander.position, lander.angle)


def update_sleep(
    sleep_time: tuple[float, float, float], bodies: tuple[tuple[float, ...], ...]
) -> tuple[tuple[float, float, float], bool]:
    """Box2D's island sleep timers after a step: ``(new timers, island falls asleep)``.

    Mirrors ``b2Island::Solve``: a body moving faster than the tolerances resets its timer, a
    slower one adds ``dt`` (float32); the island sleeps when the smallest timer reaches 0.5 s.
    """
    out = []
    for st, (_, _, _, vx, vy, w) in zip(sleep_time, bodies, strict=True):
        if abs(w) > 0.05 or abs(vx) > 0.02 or abs(vy) > 0.02:  # clearly above the tolerances
            out.append(0.0)
            continue
        fw, fx, fy = _F32(w), _F32(vx), _F32(vy)
        if fw * fw > _ANG_TOL_SQR or fx * fx + fy * fy > _LIN_TOL_SQR:
            out.append(0.0)
        else:
            out.append(float(_F32(st) + _DT))
    return (out[0], out[1], out[2]), min(out) >= _TIME_TO_SLEEP


def terrain_of(env: Any) -> tuple[float, ...]:
    """The smoothed terrain heights a gymnasium LunarLander drew at its last reset."""
    polys = env.sky_polys
    return tuple(float(p[0][1]) for p in polys) + (float(polys[-1][1][1]),)


def observation(state: LunarLanderState) -> np.ndarray:
    """The 8-dim float32 observation gymnasium returns for ``state`` (same expressions)."""
    return np.array(_obs_list(state.bodies[0], state.ground_contact), dtype=np.float32)


def _obs_list(lander: tuple[float, ...], contact: tuple[bool, bool]) -> list[float]:
    x, y, angle, vx, vy, w = lander
    return [
        (x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2),
        (y - (HELIPAD_Y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2),
        vx * (VIEWPORT_W / SCALE / 2) / FPS,
        vy * (VIEWPORT_H / SCALE / 2) / FPS,
        angle,
        20.0 * w / FPS,
        1.0 if contact[0] else 0.0,
        1.0 if contact[1] else 0.0,
    ]


class EnvReader:
    """Snapshots a (stock) gymnasium LunarLander env; rebuilt after every reset."""

    def __init__(self, env: Any) -> None:
        check_layout()
        self.env = env
        self.bodies = (env.lander, env.legs[0], env.legs[1])
        self.views = tuple(BodyView(b) for b in self.bodies)
        self.joints = (JointView(env.legs[0].joint), JointView(env.legs[1].joint))
        self.index = FixtureIndex(self.bodies, env.moon)
        self.contact_manager = env.world.contactManager
        self.terrain = terrain_of(env)

    def state(self, sleep_time: tuple[float, float, float], t: int) -> LunarLanderState:
        env = self.env
        bodies = self.bodies
        awake = (bool(bodies[0].awake), bool(bodies[1].awake), bool(bodies[2].awake))
        return LunarLanderState(
            bodies=read_bodies(self.views),
            joints=(self.joints[0].read(), self.joints[1].read()),
            contacts=read_contacts(env.world, self.contact_manager, self.index),
            contact_order=read_contact_order(env.world, self.contact_manager, self.index),
            awake=awake,
            sleep_time=sleep_time if all(awake) else (0.0, 0.0, 0.0),
            ground_contact=(bool(env.legs[0].ground_contact), bool(env.legs[1].ground_contact)),
            game_over=bool(env.game_over),
            prev_shaping=None if env.prev_shaping is None else float(env.prev_shaping),
            wind_idx=int(env.wind_idx),
            torque_idx=int(env.torque_idx),
            t=int(t),
            terrain=self.terrain,
        )


# ---------------------------------------------------------------------------------------------
# The planning world


def _box2d() -> Any:
    import Box2D

    return Box2D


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

    def initial(self, rng: np.random.Generator) -> LunarLanderState:
        return self.initial_from_seed(int(rng.integers(0, 2**31 - 1)))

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
