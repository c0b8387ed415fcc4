"""Interaction blocks of the procedural generator: where to stand and where to put the hands on an
object (grasp planning per category and size), and the body motion of reaching, grasping,
lifting, putting down and releasing it, the object held rigidly in the grasp.

Everything about a grasp is in the object frame (`Grasp`), so the same grasp serves the pick-up,
the carry and the put-down: the object lands exactly at its goal because the wrists are solved to
the goal pose composed with the grasp. Low objects are reached by bending the knees and the spine
with the feet planted (analytic leg IK), high ones by the arms alone (damped least squares IK).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from typing import NamedTuple

import numpy as np
import trimesh

from hoigen.body.hand import hand_model, hand_points_from_angles, palm_contact_point
from hoigen.body.ik import solve_ik, swivel_arm
from hoigen.body.skeleton import BodyModel
from hoigen.clip import Clip
from hoigen.conventions import (
    FINGER_CHAINS,
    FPS,
    GRAVITY,
    JOINT_INDEX,
    NUM_BODY_JOINTS,
    NUM_JOINTS,
    REFERENCE_HEIGHT_M,
    SIDES,
    WRIST,
    facing_vector,
    hand_slice,
    yaw_of_vector,
)
from hoigen.errors import NoGraspError
from hoigen.geometry.interpolation import minimum_jerk, slerp_matrices
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    rot_z,
    yaw_from_matrix,
)
from hoigen.grasp.provider import GraspRequest
from hoigen.grasp.types import Grasp, HandGrasp
from hoigen.procedural.clearance import CLEARANCE_MARGIN_M, FINE_AXIS_SAMPLES, Furniture, body_depth, swing_leg_points
from hoigen.procedural.fingers import (
    HAND_REACH_M,
    close_fingers,
    finger_track,
    fingertip_gaps,
    grasp_clearance,
)
from hoigen.procedural.posture import (
    ARM_JOINTS,
    clip_fk,
    leg_geometry,
    place_feet,
    relaxed_pose_body,
    rx,
    standing_pelvis_height,
    standing_state,
)
from hoigen.scene.mesh import MeshSDF

# --- grasp choice ------------------------------------------------------------------------------
# Held with one hand: tall, thin things (a pole to hold). Unknown kinds are judged by shape.
ONE_HAND_CATEGORIES = frozenset({"floor_lamp", "clothes_stand", "tripod"})
TALL_THIN_RATIO = 2.5  # height / largest footprint side above which an object is held one-handed
# Two hands on opposite faces at most this far apart (fraction of stature; ~0.95 m at 1.70 m).
MAX_TWO_HAND_SPAN_OF_STATURE = 0.56
# Grasp line: this far in from the object's near face (clipped to a fraction of its depth).
GRASP_INSET_M = (0.07, 0.14)
GRASP_INSET_OF_DEPTH = 0.3
# Box-like objects: hands this far below the top (a fraction of the height, clipped), where
# people hold a box or bin; the corpus varies it as a fraction of the height.
BELOW_TOP_OF_HEIGHT = 0.25
BELOW_TOP_RANGE_M = (0.06, 0.15)
BELOW_TOP_M = 0.02  # objects with a top (tables, chairs): hands just below it, on the edge
# A part rising this far above an object's own top (a chair's backrest) whose upper vertices (the
# top RAISED_PART_TOP_SHARE of its rise: not armrests) lie on average this far (fraction of the
# depth) toward the person from the centre is held at its sides near its top instead of the top's edge.
RAISED_PART_ABOVE_TOP_M = 0.1
RAISED_PART_TOP_SHARE = 0.3
RAISED_PART_NEAR_OF_DEPTH = 0.15
MIN_FACE_ALIGNMENT = np.cos(np.radians(35.0))  # a hit face's normal vs. the grasp axis
# A table's hand place is under its top when a line straight up from this far out of the face
# there meets the table (a pedestal table's column, a leg or an apron under the top's edge).
UNDER_TOP_PROBE_M = 0.01
TOP_GRASP_SPREAD_M = 0.4  # hands this far apart on the top of a flat thing
# One-handed pole grasp: the palm faces the pole from the side, turned this far from the body's
# forward direction toward the midline (a hammer grip with the thumb up).
POLE_PALM_TURN_DEG = 62.0
POLE_HAND_HEIGHT_OF_STATURE = 0.55
POLE_HEIGHT_RANGE = (0.3, 0.75)  # of the object's height
ONE_HAND_LATERAL_M = 0.17  # the pelvis stands this far to the side of a one-handed grasp
# The palm comes in to a pole along its normal (and leaves along it): a height or palm turn where
# the palm, on that way in, goes further than this into another part of the object (a tripod's leg
# beside its column) is tried after those where it stays out ...
POLE_APPROACH_PENETRATION_M = 0.005
POLE_APPROACH_SAMPLES_M = np.linspace(0.01, 0.14, 8)
POLE_PALM_TURN_EXTRA_DEG = (-30.0, 30.0)
# ... as is one whose closed fingers stop short of the pole (a finger on a leg: FINGERTIP_GAP_M).
# Palm placement: the closest hand point sits this far outside the surface.
PALM_CLEARANCE_M = 0.0015
MAX_PLACEMENT_GAP_M = 0.005  # a placement whose palm stays further than this is rejected
MAX_PLACEMENT_PENETRATION_M = 0.0025
# A placement whose closest three fingertips, closed, stay further than this from the object on
# average (curled past a thin panel's edge, stopped on another part) is taken only where no other
# place, on these faces or others no wider apart than the hands can span, lets them touch.
FINGERTIP_GAP_M = 0.005
FINGERTIPS_CLOSED = 3
FINGERTIP_MORE_PLACEMENTS = 12  # other places tried after such a one, at most
# Fingers of a two-handed grasp point forward, pitched down by this (more for low grasps).
FINGER_PITCH_DEG = (15.0, 55.0)

# --- standing and reaching ---------------------------------------------------------------------
# Where to stand: the wrists within COMFORT_REACH_OF_ARM of the shoulders (never beyond
# MAX_REACH_OF_ARM), the knees (low objects) or the belly clear of the object's near face.
COMFORT_REACH_OF_ARM = 0.86
MAX_REACH_OF_ARM = 0.96
KNEE_CLEARANCE_M = 0.03
KNEE_HEIGHT_OF_STATURE = 0.3  # wrists below this (world): the knees are what comes close
MIN_STAND_DISTANCE_OF_STATURE = 0.1
BODY_RADIUS_OF_STATURE = 0.15  # keep-out clearance of the standing body, hands at its sides (~25 cm at 1.70 m)
KEEP_OUT_SEARCH_M = 1.5
# A knee/trunk bend s in [0, 1] of a Posture: the trunk pitches forward by up to its
# trunk_pitch_max_deg (pelvis and spine share it), the pelvis drops by up to its knee_drop_of_leg
# of the leg length (knees bend, feet stay planted) and moves back by hip_back_of_stature to keep
# the balance. NECK_COUNTER_SHARE of the pitch is taken back at the neck (eyes on the hands).
NECK_COUNTER_SHARE = 0.3
KNEE_DROP_EXPONENT = 1.2  # the knees bend mostly in deep reaches
MAX_KNEE_DROP_OF_LEG = 0.86  # deeper than this the thighs would press on the calves


@dataclass(frozen=True)
class Posture:
    """How a person bends to reach down: trunk pitch at full bend (degrees), the pelvis' share
    of it, the pelvis drop at full bend (fraction of the leg length) and the hips' move back
    (fraction of stature)."""

    name: str
    trunk_pitch_max_deg: float
    pelvis_pitch_share: float
    knee_drop_of_leg: float
    hip_back_of_stature: float


# Stoop: legs nearly straight, hips back, the trunk folds (leaning over a table, a light thing
# on a seat); half squat: knees and trunk share the bend; squat: the knees take it, trunk upright-
# ish (heavy or low things).
POSTURES = {
    "stoop": Posture("stoop", 88.0, 0.62, 0.22, 0.11),
    "half_squat": Posture("half_squat", 85.0, 0.55, 0.62, 0.07),
    "squat": Posture("squat", 68.0, 0.45, 0.85, 0.035),
}
DEFAULT_POSTURE = "half_squat"
# Which postures people use by how low the hands go (world height / stature) and their odds.
POSTURE_CHOICES = (
    (0.30, {"stoop": 0.55, "half_squat": 0.45}),  # a seat, a low table: hands above 30 % of stature
    (0.15, {"half_squat": 0.5, "squat": 0.3, "stoop": 0.2}),  # a low box, a bin's rim
    (0.0, {"half_squat": 0.6, "squat": 0.4}),  # at the floor: nobody reaches it with straight legs
)
HEAVY_KG = 10.0  # heavier things near the floor are lifted from a squat or half squat


def choose_posture(body: BodyModel, hand_z_world: float, mass_kg: float = 0.0,
                   rng: np.random.Generator | None = None) -> str:
    """The posture to reach hands at `hand_z_world`: the likeliest for that height (rng None) or
    one drawn by the odds of POSTURE_CHOICES."""
    h = hand_z_world / body.height_m
    odds = next(o for lo, o in POSTURE_CHOICES if h >= lo)
    if mass_kg > HEAVY_KG and h < POSTURE_CHOICES[0][0]:
        odds = {"squat": 0.6, "half_squat": 0.4}
    names = list(odds)
    p = np.array([odds[n] for n in names])
    if rng is None:
        return names[int(np.argmax(p))]
    return names[int(rng.choice(len(names), p=p / p.sum()))]


# Bends beyond 1 squat deeper (the trunk pitch stays at its maximum): for things on the floor.
BEND_CANDIDATES = np.round(np.arange(0.0, 1.31, 0.1), 6)
# Hands at or above this fraction of stature need no bend; at the floor the full bend.
NO_BEND_HAND_HEIGHT_OF_STATURE = 0.47
BEND_SMOOTH_FRAMES = 4.0  # Gaussian smoothing (frames) of the bend that follows the hands
IK_TOL_M = 5e-4
IK_TOL_RAD = np.radians(0.5)
IK_ITERS = 60
IK_MAX_STEP_RAD = 0.2  # an arm joint turning more than this in one frame (6 rad/s) is a jump
ARM_FLIP_RAD = 0.45  # ... and one turning this much (13.5 rad/s; the quality bound is 15) a flip
IK_CHUNK_FRAMES = 3
REACH_OK_M = 0.004  # a reach whose IK ends further than this from the target is not taken
# The hand comes in along the surface normal from this far out (the first that keeps the arm out
# of the object and the furniture on the way) ...
PRE_GRASP_OFFSETS_M = (0.14, 0.20, 0.26, 0.08)
# Where a pre-grasp point is only reached by bending the trunk or legs into the furniture (a hand
# 14 cm out beyond a box's far side, out of reach unless the person folds over the table), the hand
# comes in from nearer.
PRE_GRASP_NEAR_OFFSETS_M = (0.08, 0.04)
# The arms swing to the pre-grasp pose in step with the bend, or where that takes a hand into the
# furniture, ahead of it: done at these fractions of the bend's time (the first that stays out).
REACH_ARM_LEADS = (1.0, 0.85, 0.7, 0.5)
RELEASE_OFFSET_M = 0.10  # ... and leaves along it this far, then draws back toward the body
CLEAR_CHECK_EVERY = 3  # frames
# Arms relaxing while standing up that lift a wrist this much (of stature) above where it starts
# and ends relax by way of the hands drawn back to the body instead.
RELAX_MAX_RISE_OF_STATURE = 0.05
RETRACT_FORWARD_OF_STATURE = 0.12  # wrists this far in front of the shoulders before the arms relax

# --- carrying ----------------------------------------------------------------------------------
# Wrist heights to carry at, in preference order: low, the arms hanging with the elbows bent a
# little (people carry near the waist, not at the chest), higher only when the object would
# otherwise hang in front of the knees.
# Candidates that the swinging legs would hit (clearance.swing_leg_points) come last.
CARRY_HAND_HEIGHTS_OF_STATURE = (0.47, 0.50, 0.53, 0.56, 0.60, 0.64, 0.68, 0.72)
BELLY_CLEARANCE_OF_STATURE = 0.11  # the object's near face stays this far in front of the pelvis
CARRY_MIN_FORWARD_OF_STATURE = 0.15
MIN_LIFT_M = 0.06
ONE_HAND_CARRY_FORWARD_OF_STATURE = 0.2  # a lifted object clears its support by at least this

# Large, heavy things standing on the floor (a table, a desk) whose weight held level by one side
# would need more than this moment at the hands (N m: 6 kg held 1 m out from the grip) are tipped
# instead: the near side lifted about the far side's bottom edge, which stays on the floor, and
# pushed or dragged along on it (Manipulation.tip); the hands then carry what the floor does not,
# about half the weight, and no moment.
TIP_MIN_TORQUE_NM = 60.0
# ... and so are long flat things held by their near end whose centre lies more than this beyond
# the hands (a yoga mat, a board: held level, 1.8 m of it would stick out in front like a plank):
# the far end slides on the floor while the hands lift and guide the near one.
TIP_MIN_LEVER_M = 0.6
TIP_FLAT_OF_LENGTH = 0.1  # flat: no taller than this share of its length along the way to its centre
TIP_RISE_M = 0.10  # the near side's bottom clears the floor by this while tipped
FLOOR_TOUCH_M = 0.02  # an object whose bottom is this close to the floor stands on it
TIP_MAX_DEG = 30.0  # tipped at most this far (a flat thing, with no legs to splay: TIP_MAX_FLAT_DEG)
TIP_MAX_FLAT_DEG = 45.0
TIP_GRIP_OF_STATURE = 0.6  # ... and so far that the hands come this high (~1.05 m at 1.75 m)
# The trunk comes up from the reach until the arms hold it at this reach (leaving the arms room for
# the walk's bob; between COMFORT_REACH_OF_ARM and MAX_REACH_OF_ARM).
TIP_REACH_OF_ARM = 0.9

# --- timing (seconds at speed 1) ---------------------------------------------------------------
REACH_S = (0.75, 0.55)  # base + per unit of bend
FINAL_APPROACH_S = 0.5
GRASP_HOLD_S = 0.2
LIFT_S = (0.8, 0.5)
PUT_DOWN_S = (0.9, 0.5)
RELEASE_S = 0.4
RETRACT_S = 0.4
# A release whose arms or hands go into the object or the furniture on the way off is done
# again with the hands leaving along the surface normals this far (Manipulation._release).
RELEASE_FAR_OFFSET_M = 0.20
# ... or, where leaving along the normals meets something close beside the object (a bin set down
# against a sideboard), with the hands coming this far off it and rising RELEASE_OFFSET_M.
RELEASE_UP_NORMAL_M = 0.015
RELEASE_RISE_M = 0.02  # on every way off the hands rise this much as well
STAND_UP_S = (0.6, 0.5)


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _frames(seconds: float, speed: float) -> int:
    return max(2, int(round(seconds * FPS / max(speed, 1e-3))))


def wrist_rotation(side: str, palm_in: np.ndarray, finger_dir: np.ndarray) -> np.ndarray:
    """Global wrist rotation (3, 3) whose palm faces `palm_in` and whose fingers point along
    `finger_dir` (made orthogonal to it). Hand frames at rest (body.hand): palms -y, left
    fingers +x, right fingers -x, thumbs +z."""
    n = _unit(palm_in)
    d = _unit(finger_dir - np.dot(finger_dir, n) * n)
    ex = d if side == "left" else -d
    ey = -n
    return np.stack([ex, ey, np.cross(ex, ey)], axis=1)


def wrist_rotation_thumb(side: str, palm_in: np.ndarray, thumb_dir: np.ndarray) -> np.ndarray:
    """Global wrist rotation (3, 3) with the palm facing `palm_in` and the thumb along `thumb_dir`."""
    n = _unit(palm_in)
    t = _unit(thumb_dir - np.dot(thumb_dir, n) * n)
    finger = np.cross(-n, t) if side == "left" else np.cross(n, t)
    return wrist_rotation(side, n, finger)


# --- standing to a grasp --------------------------------------------------------------------


@dataclass(frozen=True)
class Stand:
    """Where and how to stand to hold an object with a grasp: pelvis xy (2,), heading (scene
    yaw), the planned knee/trunk bend in `posture`, and how deep (metres, <= 0: clear) the body
    bent so reaches into the furniture."""

    xy: np.ndarray
    yaw: float
    bend: float
    posture: str
    depth_m: float


# Stepping back from furniture that is in the way: this far at most, in these steps.
STAND_BACK_MAX_M = 0.6
STAND_BACK_STEP_M = 0.03
ARRIVAL_STEP_M = 0.25  # the upright body this far behind a stand is checked too (the walk there)


def standing_pose(grasp: Grasp, body: BodyModel, obj_t: np.ndarray, obj_yaw: float, keep_out=None
                  ) -> tuple[np.ndarray, float, float]:
    """Pelvis xy (2,), heading (scene yaw) and planned knee/trunk bend of the person who
    holds the object with `grasp` at this upright pose: the hands within comfortable reach, the legs
    clear of the object, and the body (radius BODY_RADIUS_OF_STATURE) outside `keep_out`
    (a shapely geometry, world: the table the object goes on, other furniture) if given."""
    st = stand_for_grasp(grasp, body, obj_t, obj_yaw, keep_out)
    return st.xy, st.yaw, st.bend


# When every stand straight behind the grasp reaches into furniture (a chair pulled up to the
# table where the object lies), the person may face the object from a little to either side.
STAND_SWING_DEG = (15.0, -15.0, 30.0, -30.0)
# Where none is, the person stands a little to either side of the hands, facing straight ahead
# (beside the chair pulled up to the table, not in the gap between it and the table's edge).
STAND_SHIFT_M = (0.12, -0.12, 0.24, -0.24)


def stand_for_grasp(grasp: Grasp, body: BodyModel, obj_t: np.ndarray, obj_yaw: float, keep_out=None,
                    furniture=None, posture: str = DEFAULT_POSTURE, swing: bool = True) -> Stand:
    """The Stand of standing_pose, kept clear of `furniture` (procedural.clearance.Furniture,
    the scene's other objects as they stand now): when the body bent in `posture` would reach
    into it, the person stands further back (leaning across rather than into a table), trying
    the other postures too, then facing the object from up to 30 degrees to either side of the
    grasp's heading (STAND_SWING_DEG), then a step to either side of the hands (STAND_SHIFT_M;
    swing=False: straight behind it only); the clearest stand if none is clear. The body is
    checked bent, on its way down (upright, half bent) and on its way in (a step behind)."""
    best, fallback = _stand_around(grasp, body, obj_t, obj_yaw, keep_out, furniture, posture, 0.0)
    if best is None or best.depth_m <= CLEARANCE_MARGIN_M or not swing:
        return best or fallback
    tries = [(sw, 0.0) for sw in STAND_SWING_DEG] + [(0.0, sh) for sh in STAND_SHIFT_M]
    for sw, sh in tries:
        st, _ = _stand_around(grasp, body, obj_t, obj_yaw, keep_out, furniture, posture, np.radians(sw), sh)
        if st is not None and st.depth_m <= CLEARANCE_MARGIN_M:
            return st
        if st is not None and st.depth_m < best.depth_m - 1e-4:
            best = st
    return best


def _stand_around(grasp: Grasp, body: BodyModel, obj_t: np.ndarray, obj_yaw: float, keep_out, furniture,
                  posture: str, swing_rad: float, shift_m: float = 0.0) -> tuple[Stand | None, Stand]:
    """(the first clear stand, or else the clearest; None without furniture or when no posture
    reaches; a stand that ignores the furniture) for the person facing the grasp's heading turned
    by swing_rad, the pelvis shift_m to its left of where the grasp has it. Without furniture
    the first is returned as soon as a posture reaches."""
    obj_t = np.asarray(obj_t, float)
    facing = facing_vector(grasp.facing_rad + swing_rad)
    left = np.array([-facing[1], facing[0]])
    mid = np.mean([h.wrist_t for h in grasp.hands], axis=0)
    # Each wrist as (side, lateral offset to the pelvis' left, height, how far ahead of the wrists'
    # midpoint). lateral_m is to the left of the grasp's own heading: a turned body keeps that
    # pelvis point and has one wrist ahead of the other.
    if swing_rad or shift_m:
        lateral = facing_vector(grasp.facing_rad + np.pi / 2) * grasp.lateral_m + left * shift_m
        hands = [(h.side, float((h.wrist_t[:2] - mid[:2] - lateral) @ left), float(obj_t[2] + h.wrist_t[2]),
                  float((h.wrist_t[:2] - mid[:2] - lateral) @ facing)) for h in grasp.hands]
    else:
        lateral = left * grasp.lateral_m
        hands = [(h.side, float((h.wrist_t[:2] - mid[:2]) @ left) - grasp.lateral_m, float(obj_t[2] + h.wrist_t[2]),
                  0.0) for h in grasp.hands]
    low = obj_t[2] + min(float(h.wrist_t[2]) for h in grasp.hands) < KNEE_HEIGHT_OF_STATURE * body.height_m
    R = rot_z(float(obj_yaw))[:2, :2]
    yaw = float(obj_yaw + grasp.facing_rad + swing_rad)

    def world(distance: float) -> np.ndarray:
        return obj_t[:2] + R @ (mid[:2] - facing * distance + lateral)

    outside = 0.0
    # With the furniture known in 3D, the body may come closer than the flat keep-out allows
    # (the thighs under a tabletop's edge, the trunk leaning over it) as long as it stays out.
    if not furniture and keep_out is not None and not keep_out.is_empty:
        from shapely.geometry import Point

        zone = keep_out.buffer(BODY_RADIUS_OF_STATURE * body.height_m)
        for d in np.arange(0.0, KEEP_OUT_SEARCH_M, 0.01):
            if not zone.contains(Point(*world(float(d)))):
                outside = float(d)
                break
    # A posture from which the wrists cannot be reached at all (a squat for a mat on the floor)
    # gives way to the next; with furniture around, the first clear stand of any posture.
    order = [posture] + [p for p in POSTURES if p != posture]
    best, fallback = None, None
    for name in order:
        d0, b0, ok = _stand_search(body, hands, grasp.near_face_m, low, outside, name)
        if fallback is None:
            fallback = Stand(world(d0), yaw, b0, name, -np.inf)
        if not ok:
            continue
        if not furniture:
            return Stand(world(d0), yaw, b0, name, -np.inf), fallback
        backs = np.arange(0.0, STAND_BACK_MAX_M + 1e-9, STAND_BACK_STEP_M)
        cands = [_stand_search(body, hands, grasp.near_face_m, low, max(outside, d0) + back, name) for back in backs]
        keep = [c for c in cands if c[2]]
        xys = np.array([world(d) for d, _, _ in keep])
        depth = stand_depths(body, furniture, xys, yaw, np.array([b for _, b, _ in keep]), name, first_clear=True)
        clear = np.flatnonzero(depth <= CLEARANCE_MARGIN_M)
        if len(clear):
            k = int(clear[0])
            return Stand(xys[k], yaw, keep[k][1], name, float(depth[k])), fallback
        i = int(np.argmin(depth))
        if best is None or depth[i] < best.depth_m - 1e-4:
            best = Stand(xys[i], yaw, keep[i][1], name, float(depth[i]))
    return best, fallback


def arms_depth(body: BodyModel, grasp: Grasp, stand: Stand, furniture, obj_t: np.ndarray, obj_yaw: float) -> float:
    """How deep (metres) the upper arms and forearms reach into `furniture` (which should hold
    the object itself) when the person at `stand` holds the object at (obj_t, obj_yaw) with
    `grasp` (arm IK at the grasp): an arm that would pass through a chair's backrest to reach
    its seat rules that side out. The hands are not counted (they touch the object)."""
    stance = Stance.of(body, standing_state(body, stand.xy, stand.yaw))
    tr, ro, pb = bent_body(body, stance, np.array([stand.bend]), posture=stand.posture)
    tg = grasp.wrists_world(np.asarray(obj_t, float), rot_z(float(obj_yaw)))
    hand = np.zeros((1, 90))
    sol, _ = solve_arms(body, tr, ro, pb, hand, {sd: (p[None], R[None]) for sd, (p, R) in tg.items()})
    joints, G = body.fk(tr, ro, sol, None)
    return float(body_depth(body, furniture, joints, G, skip_joints=_NOT_UPPER_ARMS)[0])


def _bent_at_origin(body: BodyModel, posture: str, bends) -> list[tuple[np.ndarray, np.ndarray]]:
    """FK joints (55, 3) and rotations (55, 3, 3) of the body standing at the origin at yaw 0, bent
    by each of `bends` in `posture` (each built once per posture and bend, kept on the body; rotated
    about z for another heading, it is that heading's pose to within rounding)."""
    cache = body.derived(("bent_at_origin", posture), dict)
    keys = [round(float(b), 6) for b in bends]
    need = sorted(set(keys) - cache.keys())
    if need:
        stance = Stance.of(body, standing_state(body, np.zeros(2), 0.0))
        tr, ro, pb = bent_body(body, stance, np.array(need), posture=posture)
        joints, G = body.fk(tr, ro, pb, None)
        joints, G = np.asarray(joints, float), np.asarray(G, float)
        for i, k in enumerate(need):
            cache[k] = (joints[i], G[i])
    return [cache[k] for k in keys]


def stand_depths(body: BodyModel, furniture, xys: np.ndarray, yaw: float, bends: np.ndarray,
                 posture: str, first_clear: bool = False, arriving: bool = True) -> np.ndarray:
    """How deep (N,) the body standing at xys (N, 2) facing yaw, bent by bends (N,) in `posture`,
    reaches into the furniture; the arms (which reach for the object) are not counted. The body
    is posed once per distinct bend at the origin and moved to each standing point.
    first_clear: only the first clear stand is wanted: the depths after it may be too shallow.
    arriving=False: the body is not checked on its way in (upright, half bent, a step behind)."""
    bends = np.round(np.asarray(bends, float), 6)
    xyz = np.concatenate([xys, np.zeros((len(xys), 1))], axis=1)
    R = rot_z(float(yaw))

    def depth(ks: np.ndarray, bend_of: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        posed = _bent_at_origin(body, posture, bend_of)
        joints = np.stack([j for j, _ in posed]) @ R.T + xyz[ks][:, None]
        if shift is not None:
            joints = joints + shift
        G = R @ np.stack([g for _, g in posed])
        return body_depth(body, furniture, joints, G, skip_joints=_ARM_CHAIN)

    def extra(ks: np.ndarray) -> np.ndarray:
        # The person stands there upright before bending and while straightening (a thigh beside
        # a chair's seat), and the walk arrives along the heading: the upright body a step behind
        # the stand must be clear too (not a gap between a table's edge and a chair in front).
        zero = np.zeros(len(ks))
        back = -np.append(facing_vector(yaw) * ARRIVAL_STEP_M, 0.0)
        return np.maximum.reduce([depth(ks, zero), depth(ks, np.round(0.5 * bends[ks], 6)),
                                  depth(ks, zero, back)])

    every = np.arange(len(xys))
    out = depth(every, bends)
    # The last steps of the walk there swing the legs forward of the stand (a knee into a seat).
    legs, leg_r = swing_leg_points(body)
    legs = legs @ R.T
    walking = furniture.depth(legs[None] + xyz[:, None], np.broadcast_to(leg_r, (len(xys), len(leg_r)))).max(axis=1)
    out = np.maximum(out, walking)
    if not arriving:
        return out
    if first_clear:
        for k in np.flatnonzero(out <= CLEARANCE_MARGIN_M):
            out[k] = max(out[k], float(extra(np.array([k]))[0]))
            if out[k] <= CLEARANCE_MARGIN_M:
                return out
    return np.maximum(out, extra(every))


@dataclass(frozen=True)
class ReachTable:
    """Shoulders of a body bent by each BEND_CANDIDATES value, standing at the origin facing +y:
    forward (B,), height (B,), lateral to the left (2, B) for left/right; knee forward (B,)."""

    forward: np.ndarray
    height: np.ndarray
    lateral: np.ndarray
    knee_forward: np.ndarray
    arm_length: float


def reach_table(body: BodyModel, posture: str = DEFAULT_POSTURE) -> ReachTable:
    """The body's ReachTable in a posture (built once per posture, kept on the body)."""
    return body.derived(f"reach_table:{posture}", lambda: _build_reach_table(body, posture))


def _build_reach_table(body: BodyModel, posture: str) -> ReachTable:
    joints = np.stack([j for j, _ in _bent_at_origin(body, posture, BEND_CANDIDATES)])
    sh = [JOINT_INDEX["left_shoulder"], JOINT_INDEX["right_shoulder"]]
    knee = joints[:, [JOINT_INDEX["left_knee"], JOINT_INDEX["right_knee"]], 1].max(axis=1)
    off = body.rest_offsets.detach().cpu().double().numpy()
    arm = float(np.linalg.norm(off[JOINT_INDEX["left_elbow"]]) + np.linalg.norm(off[JOINT_INDEX["left_wrist"]]))
    return ReachTable(joints[:, sh, 1].mean(axis=1), joints[:, sh, 2].mean(axis=1), -joints[:, sh, 0].T,
                      knee, arm)


def _stand_search(body: BodyModel, hands: list[tuple[str, float, float, float]], near_face_m: float,
                  low: bool, min_distance_m: float = 0.0, posture: str = DEFAULT_POSTURE
                  ) -> tuple[float, float, bool]:
    """(distance from the pelvis to the wrists along the heading, planned bend) for wrists at
    (side, lateral offset to the pelvis' left, world height, how far ahead of the wrists'
    midpoint). The least bend (at least the natural one for the height) at which the wrists are
    within reach while the knees (`low` objects) or the belly stay clear of the object's near
    face; the wrists then sit at a comfortable reach. min_distance_m: stand at least this far back (something is in the way).
    The third value says whether the wrists are within reach at all (else the nearest miss)."""
    tab = reach_table(body, posture)
    s_min = _bend_for_height(body, min(h[2] for h in hands))
    best = None
    for i, s in enumerate(BEND_CANDIDATES):
        if s < s_min - 1e-9:
            continue
        d_max, d_comf = np.inf, np.inf
        for side, lat, z, fwd in hands:
            k = SIDES.index(side)
            rest = (lat - tab.lateral[k, i]) ** 2 + (z - tab.height[i]) ** 2
            r_max = (MAX_REACH_OF_ARM * tab.arm_length) ** 2 - rest
            r_comf = (COMFORT_REACH_OF_ARM * tab.arm_length) ** 2 - rest
            d_max = min(d_max, tab.forward[i] + np.sqrt(max(r_max, 0.0)) - fwd if r_max > 0 else -np.inf)
            d_comf = min(d_comf, tab.forward[i] + np.sqrt(max(r_comf, 0.0)) - fwd)
        clear = (tab.knee_forward[i] + KNEE_CLEARANCE_M) if low else BELLY_CLEARANCE_OF_STATURE * body.height_m
        need = max(near_face_m + clear, MIN_STAND_DISTANCE_OF_STATURE * body.height_m, min_distance_m)
        if d_max >= need:
            return float(np.clip(d_comf, need, d_max)), float(s), True
        if best is None or d_max > best[0]:
            best = (d_max, float(s))
    return float(max(best[0], MIN_STAND_DISTANCE_OF_STATURE * body.height_m)), best[1], False


def grasp_style(category: str, size: np.ndarray) -> str:
    """"one_hand" for poles (lamps, coat stands, tripods, anything tall and thin), else "two_hand"."""
    size = np.asarray(size, float)
    if category in ONE_HAND_CATEGORIES or size[2] > TALL_THIN_RATIO * max(size[0], size[1]):
        return "one_hand"
    return "two_hand"


def _ray_hit(mesh: trimesh.Trimesh, origin: np.ndarray, direction: np.ndarray):
    loc, _, tri = mesh.ray.intersects_location(origin[None], direction[None], multiple_hits=False)
    if len(loc) == 0:
        return None
    return loc[0], np.asarray(mesh.face_normals[tri[0]], dtype=float)


def _place_hand(body: BodyModel, side: str, R: np.ndarray, point: np.ndarray, normal_out: np.ndarray,
                mesh: trimesh.Trimesh, full_sdf: MeshSDF, where: str = "centre") -> HandGrasp:
    """Put the palm of a hand with rotation R onto `point` (its middle, or its knuckle line for a
    pole: body.hand.palm_contact_point), then close the fingers on the mesh."""
    model = hand_model(body, side)
    sdf = full_sdf.restricted(point, HAND_REACH_M)  # the triangles the hand can touch
    open_angles = np.zeros(15)
    t = point - R @ palm_contact_point(model, where) + normal_out * PALM_CLEARANCE_M
    for _ in range(3):
        d = sdf(hand_points_from_angles(model, open_angles, R, t))
        t = t + normal_out * (PALM_CLEARANCE_M - d.min())
    pose = close_fingers(body, side, R, t, mesh, sdf=sdf)
    pen, gap = grasp_clearance(body, side, pose, R, t, sdf)
    for _ in range(2):
        if pen <= MAX_PLACEMENT_PENETRATION_M / 2:
            break
        t = t + normal_out * (pen - PALM_CLEARANCE_M / 2)
        pose = close_fingers(body, side, R, t, mesh, sdf=sdf)
        pen, gap = grasp_clearance(body, side, pose, R, t, sdf)
    return HandGrasp(side, R, t, pose, normal_out, pen, gap)


# A hand placed where its forearm would pass through the object (a hand on a table's apron under
# its top, the forearm rising through the top's edge) is not taken: the forearm, taken straight on
# from the hand's axis, stays this close to the object's surface at most.
FOREARM_CLEARANCE_M = 0.02  # (as ARM_CLEARANCE_M: a forearm beside a face the palm is on may touch it)
FOREARM_SAMPLES = 16  # (1.6 cm apart: a 4 cm tabletop is not stepped over)
# Arm IK that puts an arm into the object is tried again from the arms raised this much of the
# way from the pose before the reach to straight out to the sides (the rest pose's arms).
ARMS_OUT_INIT_FRACTIONS = (0.5, 1.0)
# An arm that ends a put-down in the object or the furniture (a forearm across a box's near edge
# as it goes onto a high top) swings its elbow round the shoulder-wrist line by up to this much
# over the put-down, the hand where it is (body.ik.swivel_arm): the least deep of these angles.
PUT_DOWN_SWIVEL_RAD = tuple(np.radians(a) * s for a in (8.0, 16.0, 24.0, 32.0, 40.0, 50.0) for s in (1.0, -1.0))
# So does one that ends the reach there (per-frame IK carried on from the pre-grasp pose can keep
# an elbow fallen in over a wide bin's near rim as the hands close on its end lips), swinging out
# over the hands' last way in.
REACH_SWIVEL_RAD = PUT_DOWN_SWIVEL_RAD
# A carry whose arms end in the furniture beside the stand tucks that elbow in over its last second.
TUCK_ON_ARRIVAL_S = 1.0
TUCK_CHECK_EVERY = 3
TUCK_NEAR_M = 0.03  # (tucked in by where the arm first comes this near the furniture)
FOREARM_AXIS_RADIUS_M = 0.01


def forearm_depth(body: BodyModel, side: str, wrist_R: np.ndarray, wrist_t: np.ndarray, sdf: MeshSDF) -> float:
    """How deep (metres, > 0 inside) the forearm of a hand at (wrist_R, wrist_t) (object frame,
    z up) reaches into the object of `sdf`, the deepest of the ways arm IK may lay it: straight on
    from the hand (wrist unbent; its capsule), or, with the wrist bent, straight up to an elbow
    above the wrist or half way between (its axis, FOREARM_AXIS_RADIUS_M thick: a forearm beside
    a face the palm is on leans away from it, one under a tabletop goes through it); sampled from
    the wrist to the elbow."""
    length, radius = _forearm(body, side)
    fingers = wrist_R[:, 0] if side == "left" else -wrist_R[:, 0]  # (wrist_rotation's frame)
    up = np.array([0.0, 0.0, 1.0])
    dirs = np.stack([-fingers, up, _unit(up - fingers)])
    w = np.linspace(0.0, 1.0, FOREARM_SAMPLES + 1)[1:]
    pts = np.asarray(wrist_t, float)[None, None] + dirs[:, None] * length * w[None, :, None]
    r = np.array([radius, FOREARM_AXIS_RADIUS_M, FOREARM_AXIS_RADIUS_M])[:, None]
    return float(np.max(r - sdf(pts.reshape(-1, 3)).reshape(3, -1)))


# The upper body of a person holding an object is up and back from the hands, the head of one
# stooping over them above them: a grasp where a line from between the hands to there, having
# left the object, goes into it again (a chair's seat reached from behind its backrest, the head
# coming over the backrest) is not taken: checked on objects with a part above their own top.
UPPER_BODY_BACK_OF_STATURE = 0.2
UPPER_BODY_UP_OF_STATURE = 0.27
UPPER_BODY_SAMPLES = 64  # (1 cm apart: a thin backrest is not stepped over)
UPPER_BODY_CLEARANCE_M = 0.003
UPPER_BODY_BUNDLE_M = 0.06


def upper_body_blocked(body: BodyModel, mid: np.ndarray, facing3: np.ndarray, sdf: MeshSDF) -> bool:
    """Whether the object of `sdf` (object frame) stands between hands whose wrists' midpoint is
    `mid` (3,) and the upper body of a person facing `facing3` (3,) who holds it there."""
    H = body.height_m
    up = np.array([0.0, 0.0, 1.0])
    mid = np.asarray(mid, float)
    w = np.linspace(0.0, 1.0, UPPER_BODY_SAMPLES)[:, None]
    left = np.cross(up, facing3)
    # Toward the chest (up and back) and toward the head of a person stooping over the hands (up);
    # each a bundle of lines as wide as a head, so that a slatted backrest is not seen through.
    ends = np.stack([mid - facing3 * UPPER_BODY_BACK_OF_STATURE * H + up * UPPER_BODY_UP_OF_STATURE * H,
                     mid + up * UPPER_BODY_UP_OF_STATURE * H])
    # (none below: a line starting under a tabletop the hands hold goes up into it)
    offsets = np.stack([np.zeros(3), left, -left, up]) * UPPER_BODY_BUNDLE_M
    lines = mid[None, None] * (1.0 - w) + ends[:, None] * w  # (2, S, 3)
    pts = lines[:, None] + offsets[None, :, None]  # (2, 4, S, 3)
    d = sdf(pts.reshape(-1, 3)).reshape(-1, UPPER_BODY_SAMPLES)
    for row in d:
        out = np.flatnonzero(row > 0.0)
        if len(out) and (row[out[0]:] < -UPPER_BODY_CLEARANCE_M).any():
            return True
    return False


def _forearm(body: BodyModel, side: str) -> tuple[float, float]:
    """(length, capsule radius) of a forearm of `body`."""
    def build():
        off = body.rest_offsets.detach().cpu().double().numpy()
        wrist = WRIST[side]
        elbow = JOINT_INDEX[f"{side}_elbow"]
        caps = body.capsules
        radius = caps.radius.detach().cpu().double().numpy()[caps.joint.detach().cpu().numpy() == elbow]
        return float(np.linalg.norm(off[wrist])), float(radius.max()) if len(radius) else 0.04
    return body.derived(f"forearm:{side}", build)


def _wrist_at(body: BodyModel, side: str, R: np.ndarray, point: np.ndarray, normal_out: np.ndarray,
              where: str = "centre") -> np.ndarray:
    """The wrist (3,) of a hand with rotation R whose palm (_place_hand's `where`) touches `point`."""
    return point - R @ palm_contact_point(hand_model(body, side), where) + normal_out * PALM_CLEARANCE_M


def _bend_for_height(body: BodyModel, hand_z_world: float) -> float:
    """The least knee/trunk bend s in [0, 1] that looks natural for hands at this height."""
    top = NO_BEND_HAND_HEIGHT_OF_STATURE * body.height_m
    return float(np.clip((top - hand_z_world) / top, 0.0, 1.0))


def _near_face(mesh: trimesh.Trimesh, wrists_mid: np.ndarray, facing2: np.ndarray) -> float:
    """How far (metres, >= 0) the object reaches back from the wrists toward a body facing
    `facing2` (2,) (object frame)."""
    back = float((np.asarray(mesh.vertices)[:, :2] @ facing2).min())
    return max(float(wrists_mid[:2] @ facing2) - back, 0.0)


def plan_grasp(body: BodyModel, mesh: trimesh.Trimesh, size, category: str, toward_local_xy,
               *, object_z_m: float = 0.0, support_z_m: float | None = None, style: str | None = None,
               side: str | None = None, height_frac: float | None = None,
               finger_pitch_deg: float | None = None, sdf: MeshSDF | None = None) -> Grasp:
    """Choose where the hands go on an object and where the person stands, object frame.

    mesh: object-frame mesh; size (3,) its bbox; toward_local_xy (2,): direction from the object
    to where the person comes from (object frame), which picks the side to stand on;
    object_z_m: the object's bottom height in the world (a box on a table is reached higher);
    support_z_m: height of the object's own top if it has one (hands go just below it).
    style "one_hand"/"two_hand" (default grasp_style); side: the hand of a one-handed grasp
    (default right); height_frac, finger_pitch_deg: variations for the corpus.
    Raises NoGraspError if no face of the object can be grasped.
    """
    size = np.asarray(size, dtype=float)
    toward = _unit(np.asarray(toward_local_xy, dtype=float)[:2]) if np.linalg.norm(toward_local_xy) > 1e-9 \
        else np.array([0.0, -1.0])
    style = style or grasp_style(category, size)
    sdf = sdf or MeshSDF(mesh)
    if style == "one_hand":
        return _plan_pole_grasp(body, mesh, size, toward, object_z_m, side or "right", sdf)
    return _plan_two_hand_grasp(body, mesh, size, toward, object_z_m, support_z_m, height_frac,
                                finger_pitch_deg, sdf)


class RuleGraspProvider:
    """The procedural grasp choice as a grasp provider: per category and shape, two hands on
    opposite faces (or on the top of a flat thing), or one hand around a pole (`plan_grasp`)."""

    name = "rule"

    def grasp(self, body: BodyModel, request: GraspRequest) -> Grasp:
        return plan_grasp(body, request.mesh, request.size, request.category, request.toward_local_xy,
                          object_z_m=request.object_z_m, support_z_m=request.support_z_m, style=request.style,
                          side=request.side, height_frac=request.height_frac,
                          finger_pitch_deg=request.finger_pitch_deg, sdf=request.sdf)


class RaisedSide(NamedTuple):
    """Where a part rising above an object's own top stands (a chair's backrest): off the centre
    along object-frame `axis` (0 x, 1 y) on the `sign` side, its top spanning `middle` +- its
    half thickness along that axis."""

    axis: int
    sign: float
    middle: float

    @property
    def direction(self) -> np.ndarray:
        """(2,) object-frame unit vector from the centre toward the part."""
        d = np.zeros(2)
        d[self.axis] = self.sign
        return d


def raised_side(mesh: trimesh.Trimesh, size, support_z: float | None) -> RaisedSide | None:
    """The side of an object's raised part (a backrest rising RAISED_PART_ABOVE_TOP_M or more over
    the seat at `support_z`): the top RAISED_PART_TOP_SHARE of its rise (not armrests) lying off
    the centre by RAISED_PART_NEAR_OF_DEPTH of the depth along one axis. None if there is none."""
    h = float(size[2])
    if support_z is None or not support_z < 0.97 * h or h - support_z < RAISED_PART_ABOVE_TOP_M:
        return None
    v = np.asarray(mesh.vertices, float)
    v = v[v[:, 2] > h - RAISED_PART_TOP_SHARE * (h - support_z)]
    if not len(v):
        return None
    mean = v[:, :2].mean(axis=0)
    off = np.abs(mean) / np.maximum(np.asarray(size[:2], float), 1e-9)
    axis = int(np.argmax(off))
    if off[axis] <= RAISED_PART_NEAR_OF_DEPTH:
        return None
    return RaisedSide(axis, float(np.sign(mean[axis])), 0.5 * float(v[:, axis].min() + v[:, axis].max()))


class Tip(NamedTuple):
    """How an object is tipped to be pushed or dragged along the floor (tip_for): about the
    bottom edge of its far side, through `point` (3,) along the level `axis` (3,) (object frame;
    turning by a positive angle about it lifts the near side), by `angle` (radians) while
    carried; `load`: the share of its weight the hands then carry (the floor takes the rest)."""

    point: np.ndarray
    axis: np.ndarray
    angle: float
    load: float

    def pose(self, obj_t: np.ndarray, obj_R: np.ndarray, angle) -> tuple[np.ndarray, np.ndarray]:
        """World poses (..., 3), (..., 3, 3) of the object at level pose (obj_t (3,), obj_R (3, 3))
        tipped by `angle` (scalar or (T,)) about its edge."""
        angle = np.asarray(angle, float)
        axis_w = obj_R @ self.axis
        pivot = obj_t + obj_R @ self.point
        turn = axis_angle_to_matrix(angle[..., None] * axis_w)
        return pivot + turn @ (obj_t - pivot), turn @ obj_R


def _centre_of_mass(mesh: trimesh.Trimesh) -> np.ndarray:
    """(3,) the centre of mass of a uniform solid mesh (the bounds' centre if it is not closed).
    (metrics.naturalness has its own: the figure that checks the tipping does not share its
    arithmetic.)"""
    if mesh.is_volume:
        return np.asarray(mesh.center_mass, float)
    return 0.5 * np.asarray(mesh.bounds, float).sum(axis=0)


def tip_for(body: BodyModel, mesh: trimesh.Trimesh, grasp: Grasp, obj_t, mass_kg: float, goal_z: float
            ) -> Tip | None:
    """The Tip for an object standing on the floor (obj_t (3,)) and going onto the floor (goal_z)
    whose weight held level by this two-handed grasp would need more than TIP_MIN_TORQUE_NM at
    the hands (a large table held by one side), or that is flat and has its centre more than
    TIP_MIN_LEVER_M beyond the hands (a yoga mat held by its end); None otherwise. Tipped far enough to lift the
    near side's bottom TIP_RISE_M off the floor and bring the hands up to TIP_GRIP_OF_STATURE
    of the stature, where the arms of someone standing upright hold it (at most TIP_MAX_DEG, a flat
    thing TIP_MAX_FLAT_DEG)."""
    if grasp.style != "two_hand" or float(obj_t[2]) > FLOOR_TOUCH_M or goal_z > FLOOR_TOUCH_M:
        return None
    com = _centre_of_mass(mesh)
    grip = np.mean([h.wrist_t for h in grasp.hands], axis=0)
    d = (com - grip)[:2]
    dist = float(np.linalg.norm(d))
    if dist < 1e-9:
        return None
    d = d / dist
    v = np.asarray(mesh.vertices, float)
    bottom = v[v[:, 2] < v[:, 2].min() + FLOOR_TOUCH_M]
    proj = bottom[:, :2] @ d
    s_far, s_near = float(proj.max()), float(proj.min())
    flat = float(np.ptp(v[:, 2])) <= TIP_FLAT_OF_LENGTH * (s_far - s_near)
    if mass_kg * float(-GRAVITY[2]) * dist < TIP_MIN_TORQUE_NM and not (flat and dist > TIP_MIN_LEVER_M):
        return None
    s_com, s_grip = float(com[:2] @ d), float(grip[:2] @ d)
    if s_far - s_near < 2.0 * TIP_RISE_M or s_far - s_grip <= 1e-6:
        return None
    point = np.array([s_far * d[0], s_far * d[1], float(v[:, 2].min())])
    axis = np.array([-d[1], d[0], 0.0])
    load = float(np.clip((s_far - s_com) / (s_far - s_grip), 0.0, 1.0))
    least = float(np.arcsin(min(1.0, TIP_RISE_M / (s_far - s_near))))
    # the grip's height tipped by a: its level distance r from the edge and height h above it turned by a
    r, h = s_far - s_grip, float(grip[2] - point[2])
    most = TIP_MAX_FLAT_DEG if flat else TIP_MAX_DEG
    angles = np.radians(np.arange(0.0, most + 1e-9, 0.5))
    high = np.flatnonzero(r * np.sin(angles) + h * np.cos(angles) + float(obj_t[2])
                          >= TIP_GRIP_OF_STATURE * body.height_m)
    angle = float(angles[high[0]]) if len(high) else np.radians(most)
    return Tip(point, axis, max(least, angle), load)


def _plan_two_hand_grasp(body, mesh, size, toward, object_z, support_z, height_frac, pitch_deg, sdf) -> Grasp:
    h = float(size[2])
    span_max = MAX_TWO_HAND_SPAN_OF_STATURE * body.height_m
    options = []
    for a in (0, 1):
        b = 1 - a
        for sgn in (1.0, -1.0):
            e_b = np.zeros(2)
            e_b[b] = sgn
            options.append((size[a] > span_max, -float(toward @ e_b), a, sgn))
    options.sort(key=lambda o: (o[0], o[1]))
    z_box = h - float(np.clip(BELOW_TOP_OF_HEIGHT * h, *BELOW_TOP_RANGE_M))
    z_list = [z_box if height_frac is None else float(height_frac) * h]
    if support_z is not None and support_z > 0.15:
        z_list.insert(0 if support_z < 0.97 * h else 1, support_z - BELOW_TOP_M)
    z_list += [0.6 * h, 0.5 * h, 0.75 * h, 0.35 * h, 0.9 * h, h - BELOW_TOP_M]
    # Something stands above the object's own top (a chair's backrest above its seat): the upper
    # body may meet it (an open bin's near wall, between the hands and the body, does not count).
    raised_part = support_z is not None and support_z < 0.97 * h
    back = raised_side(mesh, size, support_z)
    # The object's own top is its top (a table): it is held by the top's edge, never under it.
    is_table = support_z is not None and not raised_part
    short = None  # the first placement whose fingers stop short of the object
    tries_after_short = 0
    for too_wide, _, a, sgn in options:
        if too_wide and short is not None:
            break
        b = 1 - a
        depth = float(size[b])
        inset = float(np.clip(GRASP_INSET_OF_DEPTH * depth, *GRASP_INSET_M))
        inset = min(inset, depth / 2)
        near = sgn * depth / 2
        b_list = [near - sgn * inset, near - sgn * inset * 0.5, near - sgn * min(1.8 * inset, depth / 2), 0.0]
        z_side = z_list
        if back is not None and back.axis == b and back.sign == sgn:
            # The raised part stands on the near side (a chair come to from behind its backrest):
            # the hands hold its sides near its top, the body upright behind it, rather than
            # reaching round it for the seat with the head over it.
            z_side = [z_box if height_frac is None else max(float(height_frac) * h, support_z + 0.5 * (h - support_z)),
                      h - BELOW_TOP_M] + z_list
            b_list = [back.middle] + b_list
        facing2 = np.zeros(2)
        facing2[b] = -sgn  # the body faces the object
        facing3 = np.array([facing2[0], facing2[1], 0.0])
        left2 = np.array([-facing2[1], facing2[0]])
        for z in z_side:
            if not 0.01 < z < h:
                continue
            bend = _bend_for_height(body, object_z + z)
            lo, hi = FINGER_PITCH_DEG
            pitch = np.radians(lo + (hi - lo) * bend if pitch_deg is None else pitch_deg)
            finger_dir = np.cos(pitch) * facing3 - np.sin(pitch) * np.array([0.0, 0.0, 1.0])
            for bb in b_list:
                hits = {}
                for s_a in (1.0, -1.0):
                    origin = np.zeros(3)
                    origin[a] = s_a * (size[a] / 2 + 0.5)
                    origin[b] = bb
                    origin[2] = z
                    direction = np.zeros(3)
                    direction[a] = -s_a
                    hit = _ray_hit(mesh, origin, direction)
                    if hit is None or hit[1][a] * s_a < MIN_FACE_ALIGNMENT:
                        break
                    if is_table and _ray_hit(mesh, hit[0] + hit[1] * UNDER_TOP_PROBE_M, np.array([0.0, 0.0, 1.0])) is not None:
                        break  # under the table's top (its column or a leg): the arms would rise through it
                    hits[s_a] = hit
                if len(hits) < 2:
                    continue
                placing = []
                for s_a, (p, n) in hits.items():
                    e_a2 = np.zeros(2)
                    e_a2[a] = s_a
                    hand_side = "left" if float(e_a2 @ left2) > 0 else "right"
                    placing.append((hand_side, wrist_rotation(hand_side, -n, finger_dir), p, n))
                # Where the arms and the upper body would go rules a place out before the hands are
                # placed (the wrists as the palm first touches; placing moves them by millimetres).
                wrists = [(sd, R, _wrist_at(body, sd, R, p, n)) for sd, R, p, n in placing]
                if any(forearm_depth(body, sd, R, t, sdf) > FOREARM_CLEARANCE_M for sd, R, t in wrists) or \
                        (raised_part and upper_body_blocked(body, np.mean([t for _, _, t in wrists], axis=0),
                                                            facing3, sdf)):
                    continue
                if short is not None:
                    tries_after_short += 1
                    if tries_after_short > FINGERTIP_MORE_PLACEMENTS:
                        return short
                hands = [_place_hand(body, sd, R, p, n, mesh, sdf) for sd, R, p, n in placing]
                if any(hg.gap_m > MAX_PLACEMENT_GAP_M or hg.penetration_m > MAX_PLACEMENT_PENETRATION_M
                       for hg in hands):
                    continue
                hands.sort(key=lambda hg: SIDES.index(hg.side))
                mid = np.mean([hg.wrist_t for hg in hands], axis=0)
                grasp = Grasp(tuple(hands), float(yaw_of_vector(facing2)), 0.0,
                              _near_face(mesh, mid, facing2), "two_hand")
                if all(_fingertips_on(body, hg, sdf) for hg in hands):
                    return grasp
                short = short or grasp
    if short is not None:  # no place on any faces where the fingers reach the object
        return short
    return _plan_top_grasp(body, mesh, size, options, sdf)


def _fingertips_on(body: BodyModel, hg: HandGrasp, sdf: MeshSDF) -> bool:
    """Whether a placed hand's closest fingertips touch the object (not curled short of a thin
    panel or stopped on another part)."""
    tips = np.sort(fingertip_gaps(body, hg.side, hg.pose, hg.wrist_R, hg.wrist_t, sdf))[:FINGERTIPS_CLOSED]
    return float(tips.mean()) <= FINGERTIP_GAP_M


def _plan_top_grasp(body, mesh, size, options, sdf) -> Grasp:
    """Palms down on the top near the person's end, fingers forward: for flat things (a mat)
    that have no faces to hold from the sides."""
    up = np.array([0.0, 0.0, 1.0])
    for _, _, a, sgn in options:
        b = 1 - a
        depth = float(size[b])
        facing2 = np.zeros(2)
        facing2[b] = -sgn
        facing3 = np.array([facing2[0], facing2[1], 0.0])
        left2 = np.array([-facing2[1], facing2[0]])
        half = min(TOP_GRASP_SPREAD_M / 2, 0.35 * float(size[a]))
        bb = sgn * (depth / 2 - float(np.clip(GRASP_INSET_OF_DEPTH * depth, *GRASP_INSET_M)))
        hands = []
        for s_a in (1.0, -1.0):
            origin = np.zeros(3)
            origin[a] = s_a * half
            origin[b] = bb
            origin[2] = float(size[2]) + 0.5
            hit = _ray_hit(mesh, origin, -up)
            if hit is None or hit[1][2] < MIN_FACE_ALIGNMENT:
                break
            e_a2 = np.zeros(2)
            e_a2[a] = s_a
            side = "left" if float(e_a2 @ left2) > 0 else "right"
            R = wrist_rotation(side, -up, facing3)
            hands.append(_place_hand(body, side, R, hit[0], hit[1], mesh, sdf))
        if len(hands) < 2 or any(h.penetration_m > MAX_PLACEMENT_PENETRATION_M for h in hands):
            continue
        hands.sort(key=lambda hg: SIDES.index(hg.side))
        mid = np.mean([hg.wrist_t for hg in hands], axis=0)
        return Grasp(tuple(hands), float(yaw_of_vector(facing2)), 0.0, _near_face(mesh, mid, facing2),
                     "two_hand")
    raise NoGraspError("no pair of opposite faces of the object, nor its top, can be grasped")


def _plan_pole_grasp(body, mesh, size, toward, object_z, side, sdf) -> Grasp:
    h = float(size[2])
    facing2 = -toward
    left2 = np.array([-facing2[1], facing2[0]])
    medial = left2 if side == "right" else -left2
    z_pref = np.clip(POLE_HAND_HEIGHT_OF_STATURE * body.height_m - object_z,
                     POLE_HEIGHT_RANGE[0] * h, POLE_HEIGHT_RANGE[1] * h)
    up = np.array([0.0, 0.0, 1.0])
    model = hand_model(body, side)
    palm_pts = model.point_joint == 0
    open_angles = np.zeros(15)
    lateral = ONE_HAND_LATERAL_M * body.height_m / REFERENCE_HEIGHT_M * (1.0 if side == "right" else -1.0)
    blocked = None  # the first placement whose way in is not clear (taken if none is)
    for extra in (0.0,) + POLE_PALM_TURN_EXTRA_DEG:
        turn = np.radians(POLE_PALM_TURN_DEG + extra)
        palm2 = np.cos(turn) * facing2 + np.sin(turn) * medial
        palm3 = np.array([palm2[0], palm2[1], 0.0])
        for z in (z_pref, z_pref + 0.1, z_pref - 0.1, z_pref + 0.2, z_pref - 0.2):
            if not 0.05 < z < h:
                continue
            hit = _ray_hit(mesh, np.array([0.0, 0.0, z]) - palm3 * (max(size[0], size[1]) + 0.5), palm3)
            if hit is None:
                continue
            p, n = hit
            n_h = np.array([n[0], n[1], 0.0])
            if np.linalg.norm(n_h) < 0.5:
                continue
            n = _unit(n_h)
            R = wrist_rotation_thumb(side, -n, up)
            if forearm_depth(body, side, R, _wrist_at(body, side, R, p, n, "knuckles"), sdf) > FOREARM_CLEARANCE_M:
                continue
            hg = _place_hand(body, side, R, p, n, mesh, sdf, "knuckles")
            if hg.gap_m > MAX_PLACEMENT_GAP_M or hg.penetration_m > MAX_PLACEMENT_PENETRATION_M:
                continue
            grasp = Grasp((hg,), float(yaw_of_vector(facing2)), lateral, 0.0, "one_hand")
            palm = hand_points_from_angles(model, open_angles, R, hg.wrist_t)[palm_pts]
            way_in = palm[None] + n * POLE_APPROACH_SAMPLES_M[:, None, None]
            if float(sdf(way_in.reshape(-1, 3)).min()) >= -POLE_APPROACH_PENETRATION_M and \
                    _fingertips_on(body, hg, sdf):
                return grasp
            blocked = blocked or grasp
    if blocked is not None:
        return blocked
    raise NoGraspError("the object has no pole to hold at a reachable height")


# --- the body: bending with the feet planted, arms by IK ---------------------------------------

SPINE_JOINTS = tuple(JOINT_INDEX[n] for n in ("spine1", "spine2", "spine3"))
NECK_JOINT = JOINT_INDEX["neck"]
# The joints holding the upper-arm and forearm capsules.
_UPPER_ARMS = tuple(j for s in ("left", "right") for j in (JOINT_INDEX[f"{s}_shoulder"], JOINT_INDEX[f"{s}_elbow"]))
# The joints whose capsules make up the arms below the shoulders (upper arms, forearms, hands).
_ARM_CHAIN = tuple(sorted({j for s in SIDES for j in ARM_JOINTS[s][1:]}
                          | {j for s in SIDES for chain in FINGER_CHAINS[s].values() for j in chain}))
_NOT_ARM_CHAIN = tuple(j for j in range(NUM_JOINTS) if j not in _ARM_CHAIN)
_NOT_UPPER_ARMS = tuple(j for j in range(NUM_JOINTS) if j not in _UPPER_ARMS)


class _BendScan(NamedTuple):
    """Manipulation._bends: per candidate bend, the bent body, the farthest shoulder-to-target
    distance, whether every target set is within reach, how deep the trunk and legs go on the way
    down to it and whether it is good (reaches, clear); and whether nearer first targets would
    help (no bend is good, but one would be for the last target set alone)."""

    tr: np.ndarray
    ro: np.ndarray
    pb: np.ndarray
    reach: np.ndarray
    reach_ok: np.ndarray
    depth: np.ndarray
    good: np.ndarray
    nearer_helps: bool


@dataclass
class Stance:
    """A standing base to bend from: one start frame (trans (3,), root (3, 3), pose_body (63,))
    and its planted ankles (world positions (2, 3) and rotations (2, 3, 3), left then right)."""

    trans: np.ndarray
    root_R: np.ndarray
    pose_body: np.ndarray
    ankles: np.ndarray
    ankle_R: np.ndarray

    @classmethod
    def of(cls, body: BodyModel, frame: Clip) -> "Stance":
        joints, G = clip_fk(body, frame.frame(-1))
        ids = [JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"]]
        return cls(frame.trans[-1].copy(), axis_angle_to_matrix(frame.root_orient[-1]),
                   frame.pose_body[-1].copy(), joints[0, ids], G[0, ids])

    @property
    def yaw(self) -> float:
        return float(heading_yaw_from_root(self.root_R))


def bent_body(body: BodyModel, stance: Stance, bend: np.ndarray, pose_hand: np.ndarray | None = None,
              posture: str = DEFAULT_POSTURE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body parameters (trans (T, 3), root_orient (T, 3), pose_body (T, 63)) of the stance bent by
    `bend` (T,) in [0, 1] (a little beyond for the floor) in the named POSTURES entry: trunk
    pitched forward, knees bent, feet exactly where they were. Arms keep the stance's local
    rotations. bend 0 gives the stance itself (legs re-solved)."""
    pst = POSTURES[posture]
    bend = np.atleast_1d(np.asarray(bend, dtype=float))
    T = len(bend)
    H = body.height_m
    pitch = np.radians(pst.trunk_pitch_max_deg) * np.minimum(bend, 1.0)
    drop = np.minimum(pst.knee_drop_of_leg * bend ** KNEE_DROP_EXPONENT, MAX_KNEE_DROP_OF_LEG) \
        * leg_geometry(body).leg_length
    back = pst.hip_back_of_stature * H * bend
    fwd = facing_vector(stance.yaw)
    trans = np.repeat(stance.trans[None], T, axis=0)
    trans[:, :2] -= back[:, None] * fwd[None]
    trans[:, 2] -= drop
    root_R = stance.root_R[None] @ rx(pst.pelvis_pitch_share * pitch)
    pose = np.repeat(stance.pose_body.reshape(1, NUM_BODY_JOINTS, 3), T, axis=0)
    spine = rx((1.0 - pst.pelvis_pitch_share) * pitch / len(SPINE_JOINTS))
    for j in SPINE_JOINTS:
        pose[:, j - 1] = matrix_to_axis_angle(axis_angle_to_matrix(stance.pose_body.reshape(-1, 3)[j - 1]) @ spine)
    neck = rx(-NECK_COUNTER_SHARE * pitch)
    pose[:, NECK_JOINT - 1] = matrix_to_axis_angle(
        axis_angle_to_matrix(stance.pose_body.reshape(-1, 3)[NECK_JOINT - 1]) @ neck)
    hand = np.zeros((T, 90)) if pose_hand is None else np.broadcast_to(pose_hand, (T, 90))
    clip = Clip(trans, matrix_to_axis_angle(root_R), pose.reshape(T, -1), np.array(hand),
                np.zeros((T, 4)))
    clip = place_feet(body, clip, stance.ankles[0], stance.ankles[1],
                      np.broadcast_to(stance.ankle_R[0], (T, 3, 3)), np.broadcast_to(stance.ankle_R[1], (T, 3, 3)))
    return clip.trans, clip.root_orient, clip.pose_body


def _level_frame(trans: np.ndarray, root_orient: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pelvis' level frame of each frame: origin (T, 3) on the floor under the pelvis and
    rotation (T, 3, 3) about z to its heading."""
    base = np.zeros((len(trans), 3))
    base[:, :2] = np.asarray(trans, float)[:, :2]
    yaw = heading_yaw_from_root(axis_angle_to_matrix(np.asarray(root_orient, float)))
    return base, rot_z(np.asarray(yaw, float))


def arm_joints(sides) -> list[int]:
    """IK-free joints for the given hands: shoulder, elbow and wrist of each."""
    return sorted(j for s in sides for j in ARM_JOINTS[s][1:])


def solve_arms(body: BodyModel, trans, root_orient, pose_body, pose_hand,
               targets: dict[str, tuple[np.ndarray, np.ndarray]], resolve_jumps: bool = True):
    """Arm IK: pose_body (T, 63) with the arms of `targets` (side -> wrist position (T, 3),
    rotation (T, 3, 3)) reaching them from the given pose; and the worst error (T,) (metres,
    plus 0.1 m per radian of orientation error).

    Frames are solved in one batch; if the solution jumps between consecutive frames (the arm
    flipping to another IK branch), the frames from the jump on are re-solved in short chunks,
    each starting from the frame before it (unless not resolve_jumps: a try that may be given up)."""
    joints = arm_joints(targets)
    tg = {WRIST[s]: (np.array(p, dtype=float), np.array(R, dtype=float)) for s, (p, R) in targets.items()}
    trans, root_orient, pose_body, pose_hand = (np.array(x, dtype=float) for x in (trans, root_orient, pose_body,
                                                                                     pose_hand))

    def run(tr, ro, pb, ph, tg_):
        res = solve_ik(body, tr, ro, pb, ph, tg_, free_joints=joints, max_iters=IK_ITERS, tol_m=IK_TOL_M,
                       tol_rad=IK_TOL_RAD)
        return res.pose_body, res.position_error_m.max(axis=-1) + 0.1 * res.rotation_error_rad.max(axis=-1)

    pose, err = run(trans, root_orient, pose_body, pose_hand, tg)
    T = len(pose)
    if T < 2 or not resolve_jumps:
        return pose, err
    jump = _first_jump(pose, joints)
    while jump is not None:
        k = jump
        for a in range(k, T, IK_CHUNK_FRAMES):
            b = min(T, a + IK_CHUNK_FRAMES)
            init = _splice(np.asarray(pose_body[a:b], float), np.broadcast_to(pose[a - 1], (b - a, 63)), joints)
            sub = {j: (np.asarray(p)[a:b], np.asarray(R)[a:b]) for j, (p, R) in tg.items()}
            pose[a:b], err[a:b] = run(trans[a:b], root_orient[a:b], init, pose_hand[a:b], sub)
        nxt = _first_jump(pose, joints)
        jump = nxt if nxt is not None and nxt > k else None
    return pose, err


def _steps(pose: np.ndarray, joints) -> np.ndarray:
    """(T - 1,) the largest angle (radians) any of `joints` turns from one frame to the next."""
    R = axis_angle_to_matrix(pose.reshape(len(pose), NUM_BODY_JOINTS, 3)[:, [j - 1 for j in joints]])
    rel = np.einsum("tjba,tjbc->tjac", R[:-1], R[1:])
    return np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)).max(axis=1)


def _first_jump(pose: np.ndarray, joints) -> int | None:
    """First frame whose arm joints turn more than IK_MAX_STEP_RAD from the frame before."""
    bad = np.flatnonzero(_steps(pose, joints) > IK_MAX_STEP_RAD)
    return int(bad[0]) + 1 if len(bad) else None


def _slerp_pose(pose_a: np.ndarray, pose_b: np.ndarray, w: np.ndarray, joints) -> np.ndarray:
    """pose_body (T, 63): pose_a with the local rotations of `joints` slerped toward pose_b by w (T,)."""
    from hoigen.geometry.interpolation import slerp_matrices

    T = len(w)
    out = np.broadcast_to(np.asarray(pose_a, float).reshape(-1, NUM_BODY_JOINTS, 3), (T, NUM_BODY_JOINTS, 3)).copy()
    A = axis_angle_to_matrix(np.broadcast_to(np.asarray(pose_a, float).reshape(-1, NUM_BODY_JOINTS, 3),
                                             (T, NUM_BODY_JOINTS, 3)))
    B = axis_angle_to_matrix(np.broadcast_to(np.asarray(pose_b, float).reshape(-1, NUM_BODY_JOINTS, 3),
                                             (T, NUM_BODY_JOINTS, 3)))
    for j in joints:
        out[:, j - 1] = matrix_to_axis_angle(slerp_matrices(A[:, j - 1], B[:, j - 1], w))
    return out.reshape(T, -1)


def _splice(base_pose: np.ndarray, arm_pose: np.ndarray, joints) -> np.ndarray:
    """base_pose (T, 63) with the local rotations of `joints` taken from arm_pose (T, 63)."""
    out = base_pose.reshape(len(base_pose), NUM_BODY_JOINTS, 3).copy()
    src = np.broadcast_to(arm_pose.reshape(-1, NUM_BODY_JOINTS, 3), out.shape)
    for j in joints:
        out[:, j - 1] = src[:, j - 1]
    return out.reshape(len(out), -1)


# --- one object's manipulation, block by block ------------------------------------------------


@dataclass
class Manipulation:
    """The interaction with one object: each block takes the previous clip's last frame and
    returns a clip that starts exactly there (hoigen.clip.concat joins them).

    obj_t (3,), obj_R (3, 3): the object's current pose (updated by the blocks); hold: the
    object's pose in the lead wrist's frame while carried (set by `lift`); bend: the current
    knee/trunk bend; stance: the planted feet it bends over; posture: how the body bends
    (POSTURES; set per pick-up and put-down); furniture: the scene around (clearance.Furniture)
    that bends and reaches keep the body out of; tip: how the object is tipped to be pushed along
    the floor instead of carried (tip_for; then `hold` is its pose in the pelvis' level frame and
    the hands follow it).
    """

    body: BodyModel
    name: str
    mesh: trimesh.Trimesh
    grasp: Grasp
    obj_t: np.ndarray
    obj_R: np.ndarray
    speed: float = 1.0
    bend: float = 0.0
    stance: Stance | None = None
    hold: tuple[np.ndarray, np.ndarray] | None = None
    arm_rest: np.ndarray = field(default_factory=relaxed_pose_body)
    posture: str = DEFAULT_POSTURE
    furniture: object = None
    sdf: MeshSDF | None = None
    tip: Tip | None = None
    tucked: bool = False  # the carry's arms were tucked in on arrival (tucked_on_arrival)

    @property
    def lead(self) -> str:
        return "right" if "right" in self.grasp.sides else self.grasp.sides[0]

    @property
    def arm_ids(self) -> list[int]:
        return arm_joints(self.grasp.sides)

    def _fingers(self, start_hand: np.ndarray, T: int, grasp_frame: int | None, release_frame: int | None,
                 closed_from_start: bool = False) -> np.ndarray:
        out = np.repeat(np.asarray(start_hand, float)[None], T, axis=0)
        for h in self.grasp.hands:
            hs = hand_slice(h.side)
            rest = np.asarray(start_hand, float)[hs]
            if closed_from_start:
                rest = hand_model(self.body, h.side).rest_pose
            g = -1 if closed_from_start else grasp_frame
            out[:, hs] = finger_track(T, rest, h.pose, g if g is not None else -1, release_frame)
            if closed_from_start and release_frame is None:
                out[:, hs] = h.pose
        return out

    def _bends(self, targets_list, stance: Stance, cands: np.ndarray, around, posture: str) -> "_BendScan":
        """The _BendScan of the candidate bends `cands` of `posture` (depths into `around`)."""
        body = self.body
        # The body bends there through every bend short of it (knees pushed forward into a chair's
        # seat on the way down to a deeper squat that clears it): the bends below the candidates
        # (bend 0, the stance itself, is where the walk left it) are posed with them.
        lower = BEND_CANDIDATES[(BEND_CANDIDATES > 1e-9) & (BEND_CANDIDATES < cands[0] - 1e-9)]
        tr, ro, pb = bent_body(body, stance, np.concatenate([lower, cands]), posture=posture)
        joints, G = body.fk(tr, ro, pb, None)
        on_way = body_depth(body, around, joints, G, skip_joints=_ARM_CHAIN)
        n = len(lower)
        tr, ro, pb, joints = tr[n:], ro[n:], pb[n:], joints[n:]
        arm = reach_table(body, posture).arm_length
        reach = np.zeros(len(cands))
        reach_last = np.zeros(len(cands))  # the last target set's alone
        for tg in targets_list:
            reach_last = np.zeros(len(cands))
            for side, (p, _) in tg.items():
                sh = joints[:, ARM_JOINTS[side][1]]
                reach_last = np.maximum(reach_last, np.linalg.norm(sh - p[None], axis=-1))
            reach = np.maximum(reach, reach_last)
        # Reaching comes first; among the bends that reach, those that would put the trunk or legs
        # into the furniture are not taken (unless all do: then the least deep).
        reach_ok = reach <= MAX_REACH_OF_ARM * arm
        depth = np.maximum.accumulate(on_way)[n:]  # how deep a bend goes: the deepest on its way
        good = reach_ok & (depth <= CLEARANCE_MARGIN_M)
        nearer = not good.any() and bool(((reach_last <= MAX_REACH_OF_ARM * arm) & (depth <= CLEARANCE_MARGIN_M)).any())
        return _BendScan(tr, ro, pb, reach, reach_ok, depth, good, nearer)

    def _search_bend(self, targets_list: list[dict[str, tuple[np.ndarray, np.ndarray]]], stance: Stance,
                     arm_init: np.ndarray, hand_pose: np.ndarray, obj_pose: tuple[np.ndarray, np.ndarray],
                     switch: bool = True) -> tuple[float, list[np.ndarray]]:
        """The least bend (at least the natural one for the hand height) at which every target
        set is reached, and the arm solutions (63,) for each set. The shoulders of the bent
        candidates say which bends can reach at all; IK then tries the first few of those.
        switch: where no bend of the block's posture is clear, another posture's may be taken."""
        body = self.body
        z = min(float(p[2]) for tg in targets_list for p, _ in tg.values())
        s_min = _bend_for_height(body, z)
        cands = BEND_CANDIDATES[BEND_CANDIDATES >= s_min - 1e-9]
        if len(cands) == 0:
            cands = BEND_CANDIDATES[-1:]
        around = self._around(*obj_pose)  # (the arms are kept out of the object even in an empty room)
        ev = self._bends(targets_list, stance, cands, around, self.posture)
        if switch and not ev.good.any():
            # No bend of this posture reaches clear of the furniture and the object: another
            # posture may (a stoop over a chair's seat that a half squat's knees run into).
            for name in POSTURES:
                if name != self.posture:
                    other = self._bends(targets_list, stance, cands, around, name)
                    if other.good.any():
                        self.posture, ev = name, other
                        break
        tr, ro, pb, reach, reach_ok, depth, good = ev.tr, ev.ro, ev.pb, ev.reach, ev.reach_ok, ev.depth, ev.good
        self._nearer_helps = ev.nearer_helps
        if good.any():
            first = int(np.argmax(good))
        elif reach_ok.any():
            good = reach_ok
            first = int(np.flatnonzero(reach_ok)[np.argmin(depth[reach_ok])])
        else:
            good = np.ones(len(cands), bool)
            first = int(np.argmin(reach))
        pick = [first] + [int(i) for i in np.flatnonzero(good)[np.flatnonzero(good) > first][:2]]
        tr, ro, pb = tr[pick], ro[pick], pb[pick]
        cands = cands[pick]
        n = len(cands)
        pb = _splice(pb, np.broadcast_to(arm_init, pb.shape), self.arm_ids)
        errs, sols = [], []
        for tg in targets_list:
            batch = {s: (np.broadcast_to(p, (n, 3)), np.broadcast_to(R, (n, 3, 3))) for s, (p, R) in tg.items()}
            sol, err = solve_arms(body, tr, ro, pb, np.broadcast_to(hand_pose, (n, 90)), batch)
            errs.append(err)
            sols.append(sol)
        worst = np.max(errs, axis=0)
        if worst.min() >= REACH_OK_M and self.posture != DEFAULT_POSTURE:
            # The posture cannot bring the hands there after all: bend the usual way instead
            # (noting whether it could have, coming in from nearer: only the first set missed).
            unreached = len(errs) > 1 and bool((np.max(errs[1:], axis=0) < REACH_OK_M).any())
            self.posture = DEFAULT_POSTURE
            out = self._search_bend(targets_list, stance, arm_init, hand_pose, obj_pose, switch=False)
            self._pre_unreached = unreached
            return out
        good = np.flatnonzero(worst < REACH_OK_M)
        i = int(good[0]) if len(good) else int(np.argmin(worst))
        self._bend_depth = float(depth[pick][i])  # how deep the trunk and legs go at the bend chosen
        chosen = [s[i] for s in sols]
        if worst[i] < REACH_OK_M:
            chosen = self._arms_out_of(around, tr[i], ro[i], pb[i], hand_pose, targets_list, chosen)
        return float(cands[i]), chosen

    def _arms_out_of(self, around, tr, ro, pb, hand_pose, targets_list, sols: list[np.ndarray]) -> list[np.ndarray]:
        """Arm solutions (63,) per target set that keep the upper arms and forearms out of
        `around` (the furniture and the object): `sols` if they do, else the IK solved again from
        arms raised part or all of the way to the side (elbows out: IK started from hanging arms
        may fold an elbow in between the body and a wide box), the clearest that still reaches."""
        body = self.body

        def depth(cands: list[np.ndarray]) -> float:
            joints, G = body.fk(np.repeat(tr[None], len(cands), 0), np.repeat(ro[None], len(cands), 0),
                                np.stack(cands), None)
            return float(body_depth(body, around, joints, G, skip_joints=_NOT_UPPER_ARMS,
                                    per_axis=FINE_AXIS_SAMPLES).max())

        best = depth(sols)
        for w in ARMS_OUT_INIT_FRACTIONS:
            if best <= CLEARANCE_MARGIN_M:
                break
            init = _splice(pb[None], _slerp_pose(pb, np.zeros_like(pb), np.array([w]), self.arm_ids), self.arm_ids)
            alt = []
            for tg in targets_list:
                sol, err = solve_arms(body, tr[None], ro[None], init, hand_pose[None],
                                      {sd: (p[None], R[None]) for sd, (p, R) in tg.items()})
                if err[0] >= REACH_OK_M:
                    break
                alt.append(sol[0])
            if len(alt) == len(targets_list):
                d = depth(alt)
                if d < best - 1e-4:
                    best, sols = d, alt
        return sols

    def _bend_profile(self, stance: Stance, targets: dict[str, tuple[np.ndarray, np.ndarray]], s_from: float,
                      s_to: float) -> np.ndarray:
        """Bend (T,) from s_from to s_to that follows what the moving wrist targets (T, 3) need:
        the natural bend for their height, or more where the shoulders could not reach them.
        Bending ahead of the hands would fold the arms (and flip the elbows); lagging behind
        would stretch them."""
        body = self.body
        T = len(next(iter(targets.values()))[0])
        lo, hi = min(s_from, s_to), max(s_from, s_to)
        cands = BEND_CANDIDATES[(BEND_CANDIDATES >= lo - 1e-9) & (BEND_CANDIDATES <= hi + 1e-9)]
        cands = np.unique(np.concatenate([cands, [lo, hi]]))
        tr, ro, pb = bent_body(body, stance, cands, posture=self.posture)
        joints, _ = body.fk(tr, ro, pb, None)
        arm = reach_table(body, self.posture).arm_length
        dist = np.zeros((T, len(cands)))
        z = np.full(T, np.inf)
        for side, (p, _) in targets.items():
            sh = joints[:, ARM_JOINTS[side][1]]  # (C, 3)
            dist = np.maximum(dist, np.linalg.norm(p[:, None] - sh[None], axis=-1))
            z = np.minimum(z, p[:, 2])
        reach_ok = dist <= COMFORT_REACH_OF_ARM * arm
        first_ok = np.where(reach_ok.any(axis=1), np.argmax(reach_ok, axis=1), len(cands) - 1)
        need = np.maximum(cands[first_ok], [_bend_for_height(body, float(h)) for h in z])
        need = np.clip(need, lo, hi)
        # monotone from s_from to s_to, smooth, pinned at both ends
        prof = np.maximum.accumulate(need) if s_to >= s_from else np.maximum.accumulate(need[::-1])[::-1]
        from scipy.ndimage import gaussian_filter1d

        prof = gaussian_filter1d(prof, BEND_SMOOTH_FRAMES, mode="nearest")
        w = minimum_jerk(np.linspace(0.0, 1.0, T))
        prof = prof + (1.0 - w) * (s_from - prof[0]) + w * (s_to - prof[-1])
        return np.clip(prof, lo, hi)

    # --- blocks -------------------------------------------------------------------------------

    def _around(self, obj_t: np.ndarray | None = None, obj_R: np.ndarray | None = None):
        """The furniture and the object itself (clearance.Furniture) at (obj_t, obj_R), by default
        its current pose."""
        obj_t = self.obj_t if obj_t is None else obj_t
        obj_R = self.obj_R if obj_R is None else obj_R
        return (self.furniture or Furniture()).plus(self.name, self.mesh, self.sdf, obj_t,
                                                    float(yaw_from_matrix(obj_R)))

    def _clearest(self, make, offsets, skip: slice, then=None) -> Clip:
        """make(offset) for each offset in turn until the arms (hands included, less the frames
        `skip` of the clip where they touch the object) stay out of the furniture and the object;
        the clip kept is the one whose body goes least deep. then(clip, frames, depths), if
        given, names the offsets to try after the first from where its arms went in (depths at
        the clip's frames). The block's state (bend, stance, posture) is that of the clip kept."""
        state = (self.bend, self.stance, self.posture)
        around = self._around()
        tried = []
        todo = list(offsets)
        while todo:
            self.bend, self.stance, self.posture = state
            clip = make(todo.pop(0))
            keep = np.ones(clip.num_frames, bool)
            keep[skip] = False
            f = np.flatnonzero(keep)[::CLEAR_CHECK_EVERY]
            joints, G = self.body.fk(clip.trans[f], clip.root_orient[f], clip.pose_body[f], clip.pose_hand[f])
            depths = body_depth(self.body, around, joints, G, skip_joints=_NOT_ARM_CHAIN)
            arms = float(depths.max(initial=-np.inf))
            if clip.num_frames > 1 and _steps(clip.pose_body, self.arm_ids).max() > ARM_FLIP_RAD:
                arms = np.inf  # an arm flipping between IK branches is no way to go
            tried.append((arms, joints, G, clip, (self.bend, self.stance, self.posture)))
            if arms <= CLEARANCE_MARGIN_M:
                break
            if then is not None and len(tried) == 1:
                todo = list(then(clip, f, depths))
        if len(tried) == 1:
            keep = tried[0]
        else:  # another offset may bend the trunk differently: the whole body decides
            def whole(t):
                rest = float(body_depth(self.body, around, t[1], t[2], skip_joints=_ARM_CHAIN).max(initial=-np.inf))
                return max(t[0], rest)

            keep = min(tried, key=whole)
        self.bend, self.stance, self.posture = keep[4]
        return keep[3]

    def reach(self, start: Clip) -> Clip:
        """Bend (if the hands go low), bring the hands to the object from outside along the
        surface normals, closing the fingers; the last frame is the grasp (hands in contact).
        A hand that would sweep through the object or the furniture on its way comes in from
        further out (PRE_GRASP_OFFSETS_M); an arm that ends it in them swings its elbow out
        (REACH_SWIVEL_RAD)."""
        return self._clearest(lambda off: self._reach(start, off), PRE_GRASP_OFFSETS_M, slice(-1, None))

    def _reach(self, start: Clip, pre_offset_m: float) -> Clip:
        body = self.body
        s0 = start.frame(-1)
        self.stance = Stance.of(body, s0)
        grasp_tg = self.grasp.wrists_world(self.obj_t, self.obj_R)
        posture = self.posture
        for off in (pre_offset_m,) + tuple(o for o in PRE_GRASP_NEAR_OFFSETS_M if o < pre_offset_m):
            self.posture = posture
            self._pre_unreached = False
            pre_tg = {s: (p + self.obj_R @ self.grasp.hand(s).normal * off, R) for s, (p, R) in grasp_tg.items()}
            bent = self._search_bend([pre_tg, grasp_tg], self.stance, s0.pose_body[0], s0.pose_hand[0],
                                     (self.obj_t, self.obj_R))
            if off == pre_offset_m:
                first = (bent, pre_tg, self.posture)
            # (a posture given up because its pre-grasp point was out of reach, not the grasp, is
            # tried again from nearer too: a stoop across a desk that a half squat's chest enters)
            if self._bend_depth <= CLEARANCE_MARGIN_M or not (self._nearer_helps or self._pre_unreached):
                break
        else:  # no nearer way in lets the trunk stay out either
            bent, pre_tg, self.posture = first
        bend, (pre_arm, grasp_arm) = bent
        n1 = _frames(REACH_S[0] + REACH_S[1] * bend, self.speed)
        n2 = _frames(FINAL_APPROACH_S, self.speed)
        T = n1 + n2 + 1
        # frames 0..n1: bend and swing the arms (local slerp) to the pre-grasp pose
        u1 = minimum_jerk(np.linspace(0.0, 1.0, n1 + 1))
        bend_t = np.concatenate([bend * u1, np.full(n2, bend)])
        tr, ro, pb = bent_body(body, self.stance, bend_t, posture=self.posture)
        hands = self._fingers(s0.pose_hand[0], T, T - 1, None)
        pb[: n1 + 1] = self._swing(s0.pose_body[0], pre_arm, tr[: n1 + 1], ro[: n1 + 1], pb[: n1 + 1],
                                   hands[: n1 + 1])
        # frames n1..end: the hands move in along the normals (per-frame IK)
        u2 = minimum_jerk(np.linspace(0.0, 1.0, n2 + 1))
        tg = {s: (pre_tg[s][0][None] + (grasp_tg[s][0] - pre_tg[s][0])[None] * u2[:, None],
                  np.broadcast_to(grasp_tg[s][1], (n2 + 1, 3, 3))) for s in grasp_tg}
        init = _splice(pb[n1:], _slerp_pose(pre_arm, grasp_arm, u2, self.arm_ids), self.arm_ids)
        sol, _ = solve_arms(body, tr[n1:], ro[n1:], init, hands[n1:], tg)
        pb[n1:] = self._swivelled_out(tr[n1:], ro[n1:], sol, u2, self._around(), REACH_SWIVEL_RAD)
        tr[0], ro[0], pb[0], hands[0] = s0.trans[0], s0.root_orient[0], s0.pose_body[0], s0.pose_hand[0]
        contacts = np.zeros((T, 4))
        contacts[:, 2:] = 1.0
        for s in self.grasp.sides:
            contacts[-1, SIDES.index(s)] = 1.0
        self.bend = bend
        return Clip(tr, ro, pb, hands, contacts, {self.name: (np.repeat(self.obj_t[None], T, 0),
                                                              np.repeat(self.obj_R[None], T, 0))},
                    [{"name": "reach", "start": 0, "end": T - 1}, {"name": "grasp", "start": T - 1, "end": T}])

    def _swing(self, arm_from: np.ndarray, arm_to: np.ndarray, tr, ro, pb, hands) -> np.ndarray:
        """pose_body (n, 63) of the bending body `pb` with the arms swung (local slerp) from
        arm_from's to arm_to's over its frames, in step with the bend; or, where that takes a hand
        or forearm into the furniture or the object (a hand hanging at a table's edge carried down
        into its top as the trunk leans in), leading it (raised first, then the lean) by the first
        lead that keeps them out; in step where none does (a lead that only lessens the depth
        was tried and made other reaches worse: the later checks mend the in-step swing better)."""
        n = len(pb)
        u = np.linspace(0.0, 1.0, n)
        around = self._around()

        def swung(lead: float) -> np.ndarray:
            arms = _slerp_pose(arm_from, arm_to, minimum_jerk(np.clip(u / lead, 0.0, 1.0)), self.arm_ids)
            return _splice(pb, arms, self.arm_ids)

        def clear(cand: np.ndarray) -> bool:
            joints, G = self.body.fk(tr[1:], ro[1:], cand[1:], hands[1:])  # (frame 0: where the walk left it)
            return float(body_depth(self.body, around, joints, G, skip_joints=_NOT_ARM_CHAIN).max(initial=-np.inf)) \
                <= CLEARANCE_MARGIN_M

        in_step = swung(REACH_ARM_LEADS[0])
        if clear(in_step):
            return in_step
        for lead in REACH_ARM_LEADS[1:]:  # (swung only when the one before went in)
            cand = swung(lead)
            if clear(cand):
                return cand
        return in_step

    def _carry_targets(self, stance: Stance, over_z: float | None = None) -> list[tuple[np.ndarray, dict]]:
        """Candidate carry poses (object translation (3,), wrist targets) in preference order;
        over_z: the object's bottom (its origin) is carried no lower than this."""
        body = self.body
        H = body.height_m
        fwd = facing_vector(stance.yaw)
        tg0 = self.grasp.wrists_world(self.obj_t, self.obj_R)
        hands_mid = np.mean([p for p, _ in tg0.values()], axis=0)
        forward0 = max(CARRY_MIN_FORWARD_OF_STATURE * H, self.grasp.near_face_m + BELLY_CLEARANCE_OF_STATURE * H)
        if self.grasp.style == "one_hand":
            forward0 = max(forward0, ONE_HAND_CARRY_FORWARD_OF_STATURE * H)
        lift_z = float(hands_mid[2]) + MIN_LIFT_M
        if over_z is not None:
            lift_z = max(lift_z, float(hands_mid[2]) + float(over_z) - float(self.obj_t[2]))
        pel = stance.trans[:2]
        legs, leg_r = swing_leg_points(body)
        legs = legs @ rot_z(stance.yaw).T + np.array([pel[0], pel[1], 0.0])  # world, at this stance
        sdf = self.sdf if self.sdf is not None else MeshSDF(self.mesh)
        out, hit = [], []
        cur_fwd = float((hands_mid[:2] - pel) @ fwd)
        for hz in CARRY_HAND_HEIGHTS_OF_STATURE:
            for df in (0.0, 0.04, 0.08, -0.03):
                z = max(hz * H, lift_z)
                delta = np.zeros(3)
                delta[:2] = fwd * (forward0 + df - cur_fwd)
                delta[2] = z - hands_mid[2]
                t = self.obj_t + delta
                clear = float((sdf((legs - t) @ self.obj_R) - leg_r).min()) >= CLEARANCE_MARGIN_M
                (out if clear else hit).append((t, self.grasp.wrists_world(t, self.obj_R)))
        return out + hit

    def lift(self, start: Clip, over_z: float | None = None) -> Clip:
        """Hold a moment, then lift the object to the carry pose while standing up; the object
        follows the hands. Sets `hold` (object in the lead wrist's frame) for carrying. over_z:
        the object's bottom is carried no lower than this (above the top it goes onto)."""
        if self.tip is not None:
            return self._lift_tipped(start)
        body = self.body
        s0 = start.frame(-1)
        stance = self.stance or Stance.of(body, s0)
        cands = self._carry_targets(stance, over_z)
        tr1, ro1, pb1 = bent_body(body, stance, np.zeros(1), posture=self.posture)
        joints, _ = body.fk(tr1, ro1, pb1, None)
        arm = reach_table(body, self.posture).arm_length
        reach = np.array([max(float(np.linalg.norm(joints[0, ARM_JOINTS[sd][1]] - c[1][sd][0])) for sd in c[1])
                          for c in cands])
        feasible = np.flatnonzero(reach <= COMFORT_REACH_OF_ARM * arm)
        order = list(feasible[:2]) if len(feasible) else [int(np.argmin(reach))]
        cands = [cands[k] for k in order]
        n = len(cands)
        hand = s0.pose_hand[0]
        pb1 = _splice(np.repeat(pb1, n, 0), np.broadcast_to(s0.pose_body[0], (n, 63)), self.arm_ids)
        batch = {sd: (np.stack([c[1][sd][0] for c in cands]), np.stack([c[1][sd][1] for c in cands]))
                 for sd in self.grasp.sides}
        sol, err = solve_arms(body, np.repeat(tr1, n, 0), np.repeat(ro1, n, 0), pb1, np.broadcast_to(hand, (n, 90)),
                              batch)
        ok = np.flatnonzero(err < REACH_OK_M)
        i = int(ok[0]) if len(ok) else int(np.argmin(err))
        carry_t, carry_arm = cands[i][0], sol[i]
        nh, T, u = self._lift_timing()
        w_z = minimum_jerk(np.clip(u / 0.7, 0.0, 1.0))
        w_xy = minimum_jerk(np.clip((u - 0.2) / 0.8, 0.0, 1.0))
        w = minimum_jerk(u)
        obj_t = np.repeat(self.obj_t[None], T, 0)
        obj_t[:, :2] += w_xy[:, None] * (carry_t - self.obj_t)[None, :2]
        obj_t[:, 2] += w_z * (carry_t - self.obj_t)[2]
        obj_R = np.repeat(self.obj_R[None], T, 0)
        tr, ro, pb = bent_body(body, stance, self._bend_profile(stance, self.grasp.wrists_world(obj_t, obj_R),
                                                                  self.bend, 0.0), posture=self.posture)
        init = _splice(pb, _slerp_pose(s0.pose_body[0], carry_arm, w, self.arm_ids), self.arm_ids)
        hands = np.repeat(hand[None], T, 0)
        tg = self.grasp.wrists_world(obj_t, obj_R)
        sol, _ = solve_arms(body, tr, ro, init, hands, tg)
        pb = sol
        tr[0], ro[0], pb[0] = s0.trans[0], s0.root_orient[0], s0.pose_body[0]
        # the carried object rides on the lead wrist from now on: its pose in that wrist's frame
        joints, G = body.fk(tr[-1:], ro[-1:], pb[-1:], hands[-1:])
        Wr, Wt = G[0, WRIST[self.lead]], joints[0, WRIST[self.lead]]
        return self._lifted(Clip(tr, ro, pb, hands, self._holding(np.ones((T, 4))), {self.name: (obj_t, obj_R)}),
                            nh, (Wr.T @ obj_R[-1], Wr.T @ (obj_t[-1] - Wt)))

    def _lift_timing(self) -> tuple[int, int, np.ndarray]:
        """(hold frames nh, frames T, progress u (T,): 0 over the hold, then 0 -> 1) of a lift
        from the current bend."""
        nh = _frames(GRASP_HOLD_S, self.speed)
        nl = _frames(LIFT_S[0] + LIFT_S[1] * self.bend, self.speed)
        return nh, nh + nl + 1, np.concatenate([np.zeros(nh), np.linspace(0.0, 1.0, nl + 1)])

    def _holding(self, contacts: np.ndarray) -> np.ndarray:
        """contacts (T, 4) with the hands labelled as the grasp holds (its sides in contact)."""
        contacts = np.array(contacts, dtype=float)
        contacts[:, :2] = 0.0
        for sd in self.grasp.sides:
            contacts[:, SIDES.index(sd)] = 1.0
        return contacts

    def _lifted(self, clip: Clip, nh: int, hold: tuple[np.ndarray, np.ndarray]) -> Clip:
        """A lift's clip (its object's track in clip.objects) with its phases, the block's state
        set for carrying it: `hold`, the object where the lift leaves it, upright, no stance."""
        obj_t, obj_R = clip.objects[self.name]
        self.hold = hold
        self.obj_t, self.obj_R = obj_t[-1].copy(), obj_R[-1].copy()
        self.bend = 0.0  # (a tipped object's walk keeps the trunk's stoop; the put-down bends from it)
        self.stance = None
        return replace(clip, phases=[{"name": "hold", "start": 0, "end": nh + 1},
                                     {"name": "lift", "start": nh, "end": clip.num_frames}])

    def _lift_tipped(self, start: Clip) -> Clip:
        """Hold a moment, then tip the object up about its far side's bottom edge (self.tip)
        while standing up, the hands on it. Sets `hold` (its pose in the pelvis' level frame)."""
        body = self.body
        s0 = start.frame(-1)
        stance = self.stance or Stance.of(body, s0)
        tip = self.tip
        angle = tip.angle
        # Drawn toward the body as it comes up (its edge sliding on the floor), as far as a carried
        # object would be (_carry_targets), and stood up as far as the arms still hold it.
        fwd = facing_vector(stance.yaw)
        # (where the hands are once tipped: tipping swings them toward the far edge)
        tipped_t, tipped_R = tip.pose(self.obj_t, self.obj_R, angle)
        hands_mid = np.mean([p for p, _ in self.grasp.wrists_world(tipped_t, tipped_R).values()], axis=0)
        near = max(CARRY_MIN_FORWARD_OF_STATURE * body.height_m,
                   self.grasp.near_face_m + BELLY_CLEARANCE_OF_STATURE * body.height_m)
        cands = BEND_CANDIDATES[BEND_CANDIDATES <= self.bend + 1e-9]
        trc, roc, pbc = bent_body(body, stance, cands, posture=self.posture)
        pull = np.zeros(3)  # (from the upright pelvis)
        pull[:2] = fwd * min(0.0, near - float((hands_mid[:2] - trc[0, :2]) @ fwd))
        end_t, end_R = tipped_t + pull, tipped_R  # (tip.pose moves with the object's position)
        ends = self.grasp.wrists_world(end_t, end_R)
        jc, _ = body.fk(trc, roc, pbc, None)
        # (the walk that follows straightens the knees: the shoulders as high as standing)
        jc = jc + np.array([0.0, 0.0, 1.0]) * (standing_pelvis_height(body) - trc[:, 2])[:, None, None]
        far = np.max([np.linalg.norm(jc[:, ARM_JOINTS[sd][1]] - p, axis=-1) for sd, (p, _) in ends.items()], axis=0)
        fits = np.flatnonzero(far <= TIP_REACH_OF_ARM * reach_table(body, self.posture).arm_length)
        end_bend = float(cands[fits[0]]) if len(fits) else float(self.bend)
        nh, T, u = self._lift_timing()
        w_xy = minimum_jerk(np.clip((u - 0.2) / 0.8, 0.0, 1.0))
        obj_t, obj_R = tip.pose(self.obj_t, self.obj_R, minimum_jerk(u) * angle)
        obj_t = obj_t + w_xy[:, None] * pull
        tg = self.grasp.wrists_world(obj_t, obj_R)
        tr, ro, pb = bent_body(body, stance, self._bend_profile(stance, tg, self.bend, end_bend), posture=self.posture)
        hands = np.repeat(s0.pose_hand, T, 0)
        init = _splice(pb, np.broadcast_to(s0.pose_body[0], (T, 63)), self.arm_ids)
        pb, _ = solve_arms(body, tr, ro, init, hands, tg)
        tr[0], ro[0], pb[0] = s0.trans[0], s0.root_orient[0], s0.pose_body[0]
        base, Rz = _level_frame(tr[-1:], ro[-1:])
        return self._lifted(Clip(tr, ro, pb, hands, self._holding(np.ones((T, 4))), {self.name: (obj_t, obj_R)}),
                            nh, (Rz[0].T @ obj_R[-1], Rz[0].T @ (obj_t[-1] - base[0])))

    def attached_object(self, clip: Clip) -> tuple[np.ndarray, np.ndarray]:
        """The held object's poses (T, 3), (T, 3, 3) riding on the lead wrist of `clip` (tipped:
        moving with the pelvis' level frame, its edge on the floor)."""
        if self.tip is not None:
            hR, ht = self.hold
            base, Rz = _level_frame(clip.trans, clip.root_orient)
            return base + Rz @ ht, Rz @ hR
        joints, G = clip_fk(self.body, clip)
        Wr, Wt = G[:, WRIST[self.lead]], joints[:, WRIST[self.lead]]
        hR, ht = self.hold
        return Wt + Wr @ ht, Wr @ hR

    def carry(self, walk_clip: Clip) -> Clip:
        """A walk made with upper_body_hold, with the object riding on the wrists and the hands
        labelled in contact."""
        obj_t, obj_R = self.attached_object(walk_clip)
        if self.tip is not None:  # the hands follow the object pushed along the floor
            pb, _ = solve_arms(self.body, walk_clip.trans, walk_clip.root_orient, walk_clip.pose_body,
                               walk_clip.pose_hand, self.grasp.wrists_world(obj_t, obj_R), resolve_jumps=False)
            walk_clip = replace(walk_clip, pose_body=pb)
        contacts = self._holding(walk_clip.contacts)
        self.obj_t, self.obj_R = obj_t[-1].copy(), obj_R[-1].copy()
        objects = dict(walk_clip.objects)
        objects[self.name] = (obj_t, obj_R)
        return replace(walk_clip, contacts=contacts, objects=objects,
                       phases=[{"name": "carry", "start": 0, "end": walk_clip.num_frames}])

    def put_down(self, start: Clip, goal_t: np.ndarray, goal_R: np.ndarray) -> Clip:
        """Bring the object from the carry pose to exactly the goal pose (over first, then down;
        up first, then over onto something higher than it is carried),
        bending as needed with the feet planted; the last frame is the release."""
        body = self.body
        s0 = start.frame(-1)
        self.stance = Stance.of(body, s0)
        goal_t = np.asarray(goal_t, float)
        goal_R = np.asarray(goal_R, float)
        if self.hold is not None:
            t_now, R_now = self.attached_object(s0)
            t_now, R_now = t_now[0], R_now[0]
        else:
            t_now, R_now = self.obj_t, self.obj_R
        goal_tg = self.grasp.wrists_world(goal_t, goal_R)
        hand = s0.pose_hand[0]
        bend, (goal_arm,) = self._search_bend([goal_tg], self.stance, s0.pose_body[0], hand, (goal_t, goal_R))
        n = _frames(PUT_DOWN_S[0] + PUT_DOWN_S[1] * bend, self.speed)
        T = n + 1
        u = np.linspace(0.0, 1.0, T)
        lead, follow = minimum_jerk(np.clip(u / 0.75, 0.0, 1.0)), minimum_jerk(np.clip((u - 0.2) / 0.8, 0.0, 1.0))
        # Down onto a table: over first, then down. Up onto a high shelf: up first, then over
        # (moving over first would push the object and forearms into the shelf's front).
        w_xy, w_z = (follow, lead) if goal_t[2] > t_now[2] else (lead, follow)
        w = minimum_jerk(u)
        from hoigen.geometry.interpolation import slerp_matrices

        if self.tip is not None:
            obj_t, obj_R = self._lowered(t_now, R_now, goal_t, goal_R, lead, follow)
        else:
            obj_t = np.repeat(t_now[None], T, 0)
            obj_t[:, :2] += w_xy[:, None] * (goal_t - t_now)[None, :2]
            obj_t[:, 2] += w_z * (goal_t - t_now)[2]
            obj_R = slerp_matrices(np.broadcast_to(R_now, (T, 3, 3)), np.broadcast_to(goal_R, (T, 3, 3)), w_xy)
        obj_t[-1], obj_R[-1] = goal_t, goal_R
        tr, ro, pb = bent_body(body, self.stance, self._bend_profile(self.stance, self.grasp.wrists_world(obj_t, obj_R),
                                                                       0.0, bend), posture=self.posture)
        init = _splice(pb, _slerp_pose(s0.pose_body[0], goal_arm, w, self.arm_ids), self.arm_ids)
        hands = np.repeat(hand[None], T, 0)
        sol, _ = solve_arms(body, tr, ro, init, hands, self.grasp.wrists_world(obj_t, obj_R))
        # (arms tucked in on arrival are kept out all the way down, not only at the end)
        pb = self._swivelled_out(tr, ro, sol, w, self._around(goal_t, goal_R),
                                 every=TUCK_CHECK_EVERY if self.tucked else None)
        tr[0], ro[0], pb[0] = s0.trans[0], s0.root_orient[0], s0.pose_body[0]
        obj_t[0], obj_R[0] = t_now, R_now
        contacts = self._holding(np.ones((T, 4)))
        self.bend = bend
        self.hold = None
        self.obj_t, self.obj_R = goal_t.copy(), goal_R.copy()
        return Clip(tr, ro, pb, hands, contacts, {self.name: (obj_t, obj_R)},
                    [{"name": "put_down", "start": 0, "end": T}])

    def _lowered(self, t_now, R_now, goal_t, goal_R, w_over: np.ndarray, w_down: np.ndarray):
        """Poses (T, 3), (T, 3, 3) of a tipped object set down at its goal: its edge on the floor
        slides (w_over, turning about the edge's point) from where it is to where it goes while
        the near side comes down (w_down) about it."""
        tip = self.tip
        t_g, R_g = tip.pose(goal_t, goal_R, tip.angle)
        pivot_now, pivot_g = t_now + R_now @ tip.point, goal_t + goal_R @ tip.point
        dyaw = float(yaw_from_matrix(R_now @ R_g.T))
        t, R = tip.pose(goal_t, goal_R, (1.0 - w_down) * tip.angle)
        left = 1.0 - w_over
        turn = rot_z(left * dyaw)
        t = pivot_g + left[:, None] * (pivot_now - pivot_g) + (turn @ (t - pivot_g)[..., None])[..., 0]
        return t, turn @ R

    def _swivelled_out(self, tr, ro, pb, w, around, angles=None, every: int | None = None) -> np.ndarray:
        """pose_body (T, 63) of a put-down (or a reach, or a carry's last steps) whose last frame
        (or any of every `every`-th frame and the last, if given) holds an upper arm or forearm
        deeper than CLEARANCE_MARGIN_M in `around` (the furniture and the object; finely sampled):
        that arm swung round its shoulder-wrist line, by w (T,) of the least deep (at its deepest
        frame) of `angles` (default PUT_DOWN_SWIVEL_RAD; the hands stay on their targets); else pb."""
        body = self.body
        angles = PUT_DOWN_SWIVEL_RAD if angles is None else angles
        out = pb
        T = len(pb)
        w = np.broadcast_to(np.asarray(w, float), (T,))
        f = np.array([T - 1]) if every is None else np.unique(np.concatenate([np.arange(0, T, every), [T - 1]]))
        f = f[w[f] > 0.0] if (w[f] > 0.0).any() else f[-1:]
        for sd in self.grasp.sides:
            skip = tuple(j for j in range(NUM_JOINTS) if j not in ARM_JOINTS[sd][1:3])

            def depth(pose: np.ndarray) -> float:
                joints, G = body.fk(tr[f], ro[f], pose, None)
                return float(body_depth(body, around, joints, G, skip_joints=skip, per_axis=FINE_AXIS_SAMPLES).max())

            best, best_d = None, depth(out[f])
            if best_d <= CLEARANCE_MARGIN_M:
                continue
            for a in angles:
                d = depth(swivel_arm(body, tr[f], ro[f], out[f], sd, a * w[f]))
                if d < best_d - 1e-3:
                    best, best_d = a, d
                if best_d <= CLEARANCE_MARGIN_M:
                    break
            if best is not None:
                out = swivel_arm(body, tr, ro, out, sd, best * w)
        return out

    def tucked_on_arrival(self, walk_clip: Clip) -> Clip:
        """A carrying walk (upper body holding) whose last frame has an upper arm or forearm in
        the furniture beside the put-down stand (a chair carried by its backrest's ends, set down
        beside a sideboard: the elbow on that side out into it) with that elbow swung in round
        the shoulder-wrist line (the hands, and so the object, stay where they are), the least
        deep way (_swivelled_out): in over TUCK_ON_ARRIVAL_S up to where the arm would first go
        in, and kept in from there; else walk_clip."""
        if not self.furniture or self.tip is not None:
            return walk_clip
        body = self.body
        T = walk_clip.num_frames

        def arm_depth(f: np.ndarray) -> np.ndarray:
            joints, G = body.fk(walk_clip.trans[f], walk_clip.root_orient[f], walk_clip.pose_body[f], None)
            return body_depth(body, self.furniture, joints, G, skip_joints=_NOT_UPPER_ARMS, per_axis=FINE_AXIS_SAMPLES)

        if arm_depth(np.array([T - 1]))[0] <= CLEARANCE_MARGIN_M:  # (the common case, looked at first)
            return walk_clip
        f = np.unique(np.concatenate([np.arange(0, T, TUCK_CHECK_EVERY), [T - 1]]))
        depth = arm_depth(f)
        # (the stretch near it that ends the walk: from the last frame checked that is clear of it)
        deep = depth > -TUCK_NEAR_M
        k = int(f[len(deep) - int(np.argmin(deep[::-1]))]) if not deep.all() else 0
        n = max(2, int(round(TUCK_ON_ARRIVAL_S * FPS)))
        w = minimum_jerk(np.clip((np.arange(T) - (k - n)) / n, 0.0, 1.0))
        pb = self._swivelled_out(walk_clip.trans, walk_clip.root_orient, walk_clip.pose_body, w, self.furniture,
                                 every=TUCK_CHECK_EVERY)
        self.tucked = pb is not walk_clip.pose_body
        return replace(walk_clip, pose_body=pb) if self.tucked else walk_clip

    def _arms_fly_up(self, tr, ro, pb) -> bool:
        """Whether arms relaxing in joint space while standing up (pose_body pb (N, 63), the trunk
        rising) lift a wrist more than RELAX_MAX_RISE_OF_STATURE above both where it starts and
        where it ends: an arm reaching forward from a trunk bent over a table is raised above the
        trunk in its own frame, and turned back to hanging as the trunk rises it swings up over
        the head instead of coming down."""
        f = np.unique(np.linspace(0, len(pb) - 1, 9).round().astype(int))
        joints = np.asarray(self.body.fk(tr[f], ro[f], pb[f], None)[0], float)
        limit = RELAX_MAX_RISE_OF_STATURE * self.body.height_m
        for sd in self.grasp.sides:
            z = joints[:, WRIST[sd], 2]
            if float(z.max()) > max(float(z[0]), float(z[-1])) + limit:
                return True
        return False

    def _relax_back(self, tr, ro, pb, hands, sides, fwd: np.ndarray, keep: bool = False,
                    dense: bool = False) -> np.ndarray:
        """pose_body (N, 63) of arms relaxing while standing up (pb: the joint-space relax, its
        first frame the arms as they start) by way of the wrists of `sides` drawn back toward the
        body (along the facing `fwd`) at their height: the arms turn to that pose (IK at the
        middle frame) in the first half, then on to the relax's own pose in the second (keep: held
        there, the hands beside the body, for the next walk to relax them as it steps away).
        dense: the wrists are led there along the straight way in the first half (IK on every
        frame), not turned there in joint space (which, from arms raised above a trunk bent over
        a table, swings them up as the trunk rises)."""
        body = self.body
        N = len(pb)
        joints, G = body.fk(tr[[0, -1]], ro[[0, -1]], pb[[0, -1]], None)
        joints, G = np.asarray(joints, float), np.asarray(G, float)
        k = N // 2
        targets = {}
        for sd in sides:
            w = WRIST[sd]
            p0, p1 = joints[0, w], joints[1, w]  # p1: where it hangs at rest
            q = p0 + fwd * float((p1 - p0) @ fwd)
            q[2] = max(p0[2], p1[2])
            targets[sd] = (p0, q, G[0, w], slerp_matrices(G[0, w], G[1, w], np.array([0.5]))[0])
        i = np.arange(N) / max(N - 1, 1)
        second = np.zeros(N) if keep else minimum_jerk(np.clip((i - 0.5) / 0.5, 0.0, 1.0))
        if dense:
            u = minimum_jerk(np.arange(k + 1) / max(k, 1))
            way = {sd: (p0[None] + (q - p0)[None] * u[:, None], slerp_matrices(R0, Rq, u))
                   for sd, (p0, q, R0, Rq) in targets.items()}
            init = _splice(pb[:k + 1], np.broadcast_to(pb[0], (k + 1, 63)), self.arm_ids)
            led, _ = solve_arms(body, tr[:k + 1], ro[:k + 1], init, hands[:k + 1], way)
            rest = _slerp_pose(np.broadcast_to(led[-1], (N - k - 1, 63)), np.broadcast_to(pb[-1], (N - k - 1, 63)),
                               second[k + 1:], self.arm_ids)  # (from there on to the rest, not to pb's way)
            return _splice(pb, np.concatenate([led, rest]), self.arm_ids)
        key, _ = solve_arms(body, tr[k:k + 1], ro[k:k + 1], pb[k:k + 1], hands[k:k + 1],
                            {sd: (q[None], Rq[None]) for sd, (_, q, _, Rq) in targets.items()})
        first = minimum_jerk(np.clip(i / 0.5, 0.0, 1.0))
        there = _slerp_pose(np.broadcast_to(pb[0], pb.shape), np.broadcast_to(key[0], pb.shape), first, self.arm_ids)
        return _splice(pb, _slerp_pose(there, pb, second, self.arm_ids), self.arm_ids)

    def release(self, start: Clip) -> Clip:
        """Open the fingers and take the hands off along the surface normals, then stand up with
        the arms relaxed; the object stays where it is. Where the hands would pass through the
        object or the furniture, it is done again: leaving further out if they went in on their
        way off, with the arms relaxing by way of the body if they went in while standing up."""
        legs: dict = {}  # the arms' IK on the way off, by offset

        def then(clip: Clip, frames: np.ndarray, depths: np.ndarray) -> list[str]:
            n_leg = next(p["end"] for p in clip.phases if p["name"] == "release")
            leg = depths[frames < n_leg - 1].max(initial=-np.inf) > CLEARANCE_MARGIN_M
            up = depths[frames >= n_leg - 1].max(initial=-np.inf) > CLEARANCE_MARGIN_M
            return (["far", "up", "far+back", "back", "keep"] if up else ["far", "up"]) if leg else ["back", "keep"]

        return self._clearest(lambda way: self._release(start, way, legs), ("leave",), slice(0, 2), then)

    def _release(self, start: Clip, way: str, legs: dict) -> Clip:
        """release() one way: "leave" (the wrists leave along the surface normals by
        RELEASE_OFFSET_M as the fingers open), "far" (they leave to RELEASE_FAR_OFFSET_M, at the
        same speed, before drawing back: drawing back does not then cut across the object's side),
        "up" (they come RELEASE_UP_NORMAL_M off the surfaces and rise RELEASE_OFFSET_M: something
        stands close beside the object), "back" (the arms relax by way of the hands drawn back to
        the body, _relax_back, rather than across a table's corner), "far+back", or "keep" (the
        hands are drawn back to the body and held there: hanging at rest, they would be in the
        furniture in front)."""
        body = self.body
        s0 = start.frame(-1)
        stance = self.stance or Stance.of(body, s0)
        tg = self.grasp.wrists_world(self.obj_t, self.obj_R)
        far = "far" in way
        travel = RELEASE_FAR_OFFSET_M if far else RELEASE_OFFSET_M
        no = _frames(RELEASE_S * travel / RELEASE_OFFSET_M, self.speed)  # as fast either way
        # off the surfaces along their normals, and up
        off = RELEASE_UP_NORMAL_M if way == "up" else travel
        rise = RELEASE_RISE_M + (RELEASE_OFFSET_M if way == "up" else 0.0)
        nu = _frames(STAND_UP_S[0] + STAND_UP_S[1] * self.bend, self.speed)
        T = no + nu + 1
        hand0 = s0.pose_hand[0]
        rest_hand = hand0.copy()
        for h in self.grasp.hands:
            hs = hand_slice(h.side)
            rest_hand[hs] = hand_model(body, h.side).rest_pose
        hands = np.repeat(rest_hand[None], T, 0)
        for h in self.grasp.hands:
            hs = hand_slice(h.side)
            hands[:, hs] = finger_track(T, rest_hand[hs], hand0[hs],
                                                         -1, 0, blend_frames=no)
            hands[0, hs] = hand0[hs]
        # The wrists leave along the surface normals, then draw back toward the body (so they do
        # not sweep through a table the object stands on), then the arms relax while standing up.
        nr = _frames(RETRACT_S, self.speed)
        n_ik = no + nr + 1
        u1 = minimum_jerk(np.clip(np.arange(n_ik) / no, 0.0, 1.0))
        u2 = minimum_jerk(np.clip((np.arange(n_ik) - no) / nr, 0.0, 1.0))
        fwd = np.append(facing_vector(stance.yaw), 0.0)
        # ... to RETRACT_FORWARD_OF_STATURE in front of the shoulders (which a bent trunk carries
        # forward), never closer: an arm folded up to the shoulder flips its elbow.
        shoulder_fwd = float(np.interp(self.bend, BEND_CANDIDATES, reach_table(body, self.posture).forward))
        away = {}
        for sd, (p, R) in tg.items():
            p1 = p + (self.obj_R @ self.grasp.hand(sd).normal) * off + np.array([0.0, 0.0, rise])
            ahead = float((p1 - stance.trans) @ fwd)
            p2 = p1 - fwd * max(0.0, ahead - shoulder_fwd - RETRACT_FORWARD_OF_STATURE * body.height_m)
            away[sd] = (p[None] + (p1 - p)[None] * u1[:, None] + (p2 - p1)[None] * u2[:, None],
                        np.broadcast_to(R, (n_ik, 3, 3)))
        u3 = minimum_jerk(np.linspace(0.0, 1.0, nu + 1))
        T = n_ik + nu
        hands = np.concatenate([hands, np.repeat(hands[-1:], T - len(hands), 0)])
        bend_t = np.concatenate([np.full(n_ik, self.bend), self.bend * (1.0 - u3[1:])])
        tr, ro, pb = bent_body(body, stance, bend_t, posture=self.posture)
        if (off, rise) not in legs:  # the hands' way off is the same whichever way the arms then relax
            init = _splice(pb[:n_ik], np.broadcast_to(s0.pose_body[0], (n_ik, 63)), self.arm_ids)
            # (re-solving an arm that flips on the far way is not worth it: that way is dropped)
            legs[off, rise] = solve_arms(body, tr[:n_ik], ro[:n_ik], init, hands[:n_ik], away,
                                         resolve_jumps=not far)[0]
        sol = legs[off, rise].copy()
        pb[:n_ik] = sol
        arms = _slerp_pose(sol[-1], self.arm_rest, u3, self.arm_ids)
        pb[n_ik - 1:] = _splice(pb[n_ik - 1:], arms, self.arm_ids)
        back = "back" in way or way == "keep"
        if back or self._arms_fly_up(tr[n_ik - 1:], ro[n_ik - 1:], pb[n_ik - 1:]):
            pb[n_ik - 1:] = self._relax_back(tr[n_ik - 1:], ro[n_ik - 1:], pb[n_ik - 1:], hands[n_ik - 1:],
                                             [h.side for h in self.grasp.hands], fwd, keep=way == "keep",
                                             dense=not back)
        tr[0], ro[0], pb[0] = s0.trans[0], s0.root_orient[0], s0.pose_body[0]
        contacts = np.zeros((T, 4))
        contacts[:, 2:] = 1.0
        contacts[0, :2] = s0.contacts[0, :2]
        self.bend = 0.0
        self.stance = None
        return Clip(tr, ro, pb, hands, contacts, {self.name: (np.repeat(self.obj_t[None], T, 0),
                                                              np.repeat(self.obj_R[None], T, 0))},
                    [{"name": "release", "start": 0, "end": n_ik}, {"name": "stand_up", "start": n_ik - 1, "end": T}])
