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

The package, by job: :mod:`~agent.models.lunarlander.params` (constants, params, state),
:mod:`~agent.models.lunarlander.box2d_memory` (the solver state through ctypes),
:mod:`~agent.models.lunarlander.shared` (what the world shares) and :mod:`~agent.models.lunarlander.model`.
"""

from agent.models.lunarlander.box2d_memory import (  # noqa: F401
    _B_VEL,
    _B_XF,
    _BODY,
    _C_FIX_A,
    _C_FIX_B,
    _C_FLAGS,
    _C_MANIFOLD,
    _C_NEXT,
    _C_TOUCHING,
    _CONTACT,
    _J_IMPULSE,
    _J_LIMIT_STATE,
    _J_LOWER,
    _J_MAX_TORQUE,
    _J_MOTOR_SPEED,
    _J_UPPER,
    _M_POINT,
    _M_POINT_COUNT,
    _POINTS,
    _VEL,
    BodyView,
    ContactRecord,
    FixtureIndex,
    JointView,
    _box2d,
    _f32_at,
    _layout_checked,
    _parse_contact,
    _write_manifold,
    check_layout,
    contact_addresses,
    read_contact_order,
    read_contacts,
)
from agent.models.lunarlander.model import LunarLanderModel, _Events, _make_listener, _Planner  # noqa: F401
from agent.models.lunarlander.params import (  # noqa: F401
    _ACTIONS,
    _ANG_TOL_SQR,
    _DT,
    _F32,
    _GROUND_CLEARANCE,
    _LIN_TOL_SQR,
    _TIME_TO_SLEEP,
    CHUNKS,
    FPS,
    GRAVITY_MIN,
    HELIPAD_Y,
    LEG_DOWN,
    MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y_LOCATION,
    MAX_STEPS,
    N_ACTIONS,
    SCALE,
    SIDE_ENGINE_AWAY,
    SIDE_ENGINE_HEIGHT,
    SIDE_ENGINE_POWER,
    TURBULENCE_POWER_MAX,
    VIEWPORT_H,
    VIEWPORT_W,
    WIND_POWER_MAX,
    H,
    LunarLanderParams,
    LunarLanderState,
    W,
    _check_open,
)
from agent.models.lunarlander.shared import (  # noqa: F401
    EnvReader,
    _obs_list,
    canonicalize,
    observation,
    read_bodies,
    terrain_of,
    update_sleep,
)

__all__ = ["BodyView", "CHUNKS", "ContactRecord", "EnvReader", "FPS", "FixtureIndex", "GRAVITY_MIN", "H", "HELIPAD_Y",
           "JointView", "LEG_DOWN", "LunarLanderModel", "LunarLanderParams", "LunarLanderState",
           "MAIN_ENGINE_POWER", "MAIN_ENGINE_Y_LOCATION", "MAX_STEPS", "N_ACTIONS", "SCALE",
           "SIDE_ENGINE_AWAY", "SIDE_ENGINE_HEIGHT", "SIDE_ENGINE_POWER", "TURBULENCE_POWER_MAX",
           "VIEWPORT_H", "VIEWPORT_W", "W", "WIND_POWER_MAX", "canonicalize", "check_layout",
           "contact_addresses", "observation", "read_bodies", "read_contact_order", "read_contacts",
           "terrain_of", "update_sleep"]
