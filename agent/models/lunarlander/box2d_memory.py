"""Box2D solver state that pybox2d does not expose, read and written through ctypes at offsets that
:func:`check_layout` verifies before first use (see the package docstring: warm starting, contacts)."""

from __future__ import annotations

import ctypes
import struct
from typing import Any

from agent.models.lunarlander.params import FPS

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


def _box2d() -> Any:
    """pybox2d, imported where it is first needed."""
    import Box2D

    return Box2D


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


__all__ = ["BodyView", "ContactRecord", "FixtureIndex", "JointView", "check_layout", "contact_addresses",
           "read_contact_order", "read_contacts"]
