"""How much a motion moves like a person, measured as an animator would: body and carried objects
inside furniture, turning on the spot and the long way round, a stomping pelvis, carry heights,
the load on the hands while carrying, full freezes and fingertips off the held object (issue 9).
Pure functions on arrays plus one summary of a Motion in its scene (`motion_naturalness`); the
bounds are metrics.bounds.NATURALNESS_BOUNDS.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from hoigen.conventions import (
    FINGER_NAMES,
    FLOOR_Z,
    GRAVITY,
    JOINT_NAMES,
    SIDES,
    WRIST,
)
from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root

# --- thresholds (names carry their units) ---------------------------------------------------------
# Turning on the spot: the pelvis heading turns faster than this while the pelvis (horizontally)
# moves slower than TURN_IN_PLACE_MAX_SPEED_MPS. Gait sway stays under ~30 deg/s at 1 Hz strides.
TURN_IN_PLACE_YAW_RATE_DEG_S = 30.0
TURN_IN_PLACE_MAX_SPEED_MPS = 0.25
# A heading reversal smaller than this is jitter (gait sway), not the end of a turn.
TURN_JITTER_DEADBAND_DEG = 15.0
# A heading that stays within TURN_JITTER_DEADBAND_DEG this long ends a turn: two 180 deg turns
# the same way with a walk between are two turns, not one 360 deg loop.
TURN_HOLD_S = 1.0
# The pelvis counts as walking above this horizontal speed (pelvis acceleration, carry heights).
WALKING_MIN_SPEED_MPS = 0.3
# A full freeze: every joint slower than FREEZE_JOINT_SPEED_MPS for at least FREEZE_MIN_S.
FREEZE_JOINT_SPEED_MPS = 0.02
FREEZE_MIN_S = 0.5
# Body parts are spheres swept along each capsule's axis, sampled at most this far apart.
CAPSULE_SAMPLE_SPACING_M = 0.03
# A held object is checked against the furniture at this many of its surface points (plus its
# vertices, so box corners are never missed).
HELD_OBJECT_SURFACE_SAMPLES = 300
# The fingertip-gap bound is on the mean gap of the this many closest fingertips of a holding hand
# (a hand holds with a few fingers; the others may stay off a thin object).
FINGERTIPS_IN_GAP = 3
FINGERTIP_GAP_PERCENTILE = 95.0
PELVIS_ACCEL_PERCENTILE = 95.0
G_MPS2 = float(-GRAVITY[2])
# A carried object's vertex at most this far above the floor (or below it) rests on the floor:
# the floor may take part of the weight there (carry hand force and torque, carry_hand_load).
FLOOR_SUPPORT_M = 0.01
# carry_hand_load's least-squares rows: the weight on the floor plus what the hands carry is the
# whole weight (a row this heavy, against moment arms of metres), and, of the loads that leave
# the hands the same least moment, the one where the hands carry the least (a row this light).
_LOAD_SUM_ROW_WEIGHT = 1e3
_LOAD_TIE_ROW_WEIGHT = 1e-3


# --- sphere-swept points of the body -----------------------------------------------------------


@dataclass(frozen=True)
class BodySpheres:
    """Spheres filling the body's capsules: centres (P, 3) local to `joint` (P,), radius (P,)
    metres, capsule (P,) index into `names` (the capsule names, body.skeleton.CAPSULE_TABLE),
    hand (P,) 0 = left hand, 1 = right hand, -1 = not a hand capsule."""

    centres: np.ndarray
    joint: np.ndarray
    radius: np.ndarray
    capsule: np.ndarray
    hand: np.ndarray
    names: tuple[str, ...]


def body_spheres(body, spacing_m: float = CAPSULE_SAMPLE_SPACING_M) -> BodySpheres:
    """Spheres along every capsule axis of `body` (a BodyModel), end points included, at most
    `spacing_m` apart: the union of the spheres is the capsule (to within the sagitta between
    neighbouring spheres, under 1 mm at the default spacing for the body's radii). Built once per
    body and spacing (kept on the body)."""
    return body.derived(("naturalness_spheres", float(spacing_m)), lambda: _body_spheres(body, spacing_m))


def _body_spheres(body, spacing_m: float) -> BodySpheres:
    caps = body.capsules
    start = caps.start.detach().cpu().double().numpy()
    end = caps.end.detach().cpu().double().numpy()
    radius = caps.radius.detach().cpu().double().numpy()
    frame = caps.joint.cpu().numpy()
    hand_of_joint = {WRIST["left"]: 0, WRIST["right"]: 1}
    for j, name in enumerate(JOINT_NAMES):
        for k, side in enumerate(SIDES):
            if name.startswith(f"{side}_") and any(name[len(side) + 1:].startswith(f) for f in FINGER_NAMES):
                hand_of_joint[j] = k
    centres, joint, rad, cap, hand = [], [], [], [], []
    for i in range(len(caps)):
        n = max(2, int(np.ceil(np.linalg.norm(end[i] - start[i]) / spacing_m)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        centres.append(start[i] + s * (end[i] - start[i]))
        joint.append(np.full(n, frame[i]))
        rad.append(np.full(n, radius[i]))
        cap.append(np.full(n, i))
        hand.append(np.full(n, hand_of_joint.get(int(frame[i]), -1)))
    return BodySpheres(np.concatenate(centres), np.concatenate(joint), np.concatenate(rad),
                       np.concatenate(cap), np.concatenate(hand), tuple(caps.names))


def points_world(local: np.ndarray, joint: np.ndarray, joints: np.ndarray, global_R: np.ndarray) -> np.ndarray:
    """World positions (T, P, 3) of points `local` (P, 3) fixed in the frames of `joint` (P,),
    for FK joints (T, 55, 3) and global rotations (T, 55, 3, 3)."""
    return joints[:, joint] + (global_R[:, joint] @ np.asarray(local, dtype=float)[..., None])[..., 0]


# --- depth into one posed object ---------------------------------------------------------------


def sphere_depths(centres: np.ndarray, radius: np.ndarray, sdf, local_bounds: np.ndarray,
                  obj_trans: np.ndarray, obj_rot: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
    """How deep (T, P) metres, >= 0, spheres reach into an object posed per frame.

    centres: (T, P, 3) world; radius: (P,) metres (0 for plain points); sdf: signed distance in
    the object frame, positive outside (scene.mesh.MeshSDF: exact, ObjectGeometry.sdf);
    local_bounds: (2, 3) the object's bounding box in its frame; obj_trans (T, 3), obj_rot
    (T, 3, 3): the object's pose; active: (T, P) bool, points to check (default all). A sphere's
    depth is radius - signed distance of its centre, the exact depth of its deepest point behind a
    face it crosses. Broad phase: only centres within `radius` of the bounding box reach the SDF.
    """
    centres = np.asarray(centres, dtype=float)
    T, P = centres.shape[:2]
    out = np.zeros((T, P))
    r = np.broadcast_to(np.asarray(radius, dtype=float), (P,))
    lo, hi = np.asarray(local_bounds, dtype=float)
    R = np.asarray(obj_rot, dtype=float)
    t_obj = np.asarray(obj_trans, dtype=float)
    # Frames whose spheres' box overlaps the posed object's world box; only those are transformed.
    corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), -1).reshape(8, 3)
    world = np.einsum("tij,cj->tci", R, corners) + t_obj[:, None]
    r_max = float(r.max()) if P else 0.0
    overlap = np.all((centres.min(axis=1) - r_max < world.max(axis=1))
                     & (centres.max(axis=1) + r_max > world.min(axis=1)), axis=-1)
    if active is not None:
        active = np.asarray(active, dtype=bool)
        overlap &= np.broadcast_to(active, (T, P)).any(axis=1)
    frames = np.flatnonzero(overlap)
    if not len(frames):
        return out
    local = np.einsum("tji,tpj->tpi", R[frames], centres[frames] - t_obj[frames, None])
    near = np.all((local > lo - r[None, :, None]) & (local < hi + r[None, :, None]), axis=-1)
    if active is not None:
        near &= np.broadcast_to(active, (T, P))[frames]
    if near.any():
        f, p = np.nonzero(near)
        out[frames[f], p] = np.maximum(0.0, r[p] - sdf(local[f, p]))
    return out


# --- turning -------------------------------------------------------------------------------------


def heading_yaw(root_orient: np.ndarray) -> np.ndarray:
    """Unwrapped scene yaw (T,) radians of the pelvis heading from `root_orient` (T, 3) axis-angle
    (geometry.rotations.heading_yaw_from_root)."""
    yaw = heading_yaw_from_root(axis_angle_to_matrix(np.asarray(root_orient, dtype=float)))
    return np.unwrap(np.asarray(yaw, dtype=float))


def horizontal_speed(pelvis: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed (T,) m/s of `pelvis` (T, 3) by central differences (one-sided at the ends)."""
    p = np.asarray(pelvis, dtype=float)
    if len(p) < 2:
        return np.zeros(len(p))
    return np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * fps


def turn_in_place_fraction(heading_rad: np.ndarray, pelvis: np.ndarray, fps: float,
                           min_yaw_rate_deg_s: float = TURN_IN_PLACE_YAW_RATE_DEG_S,
                           max_speed_mps: float = TURN_IN_PLACE_MAX_SPEED_MPS) -> float:
    """Share of frames turning on the spot: |heading rate| > min_yaw_rate_deg_s while the pelvis
    moves slower than max_speed_mps. heading_rad (T,) unwrapped; pelvis (T, 3) metres."""
    h = np.asarray(heading_rad, dtype=float)
    if len(h) < 2:
        return 0.0
    rate = np.degrees(np.abs(np.gradient(h))) * fps
    turning = (rate > min_yaw_rate_deg_s) & (horizontal_speed(pelvis, fps) < max_speed_mps)
    return float(turning.mean())


@dataclass(frozen=True)
class Turn:
    """One turn of the heading: frames [start, end] and its rotation (degrees, + = counter-clockwise)."""

    start: int
    end: int
    rotation_deg: float

    @property
    def excess_deg(self) -> float:
        """Degrees turned beyond the shortest way to the same heading: |rotation| - |wrap(rotation)|."""
        r = abs(self.rotation_deg)
        return float(r - abs((self.rotation_deg + 180.0) % 360.0 - 180.0)) if r > 180.0 else 0.0


def _monotone_legs(h: np.ndarray, deadband: float) -> list[tuple[int, int]]:
    """Frame pairs (a, b) between alternating extremes of `h` (a zigzag filter): within a leg the
    heading never reverses by `deadband` or more."""
    T = len(h)
    if T < 2:
        return []
    lo = hi = 0
    direction, cand, extremes = 0, 0, []
    for t in range(1, T):
        if direction == 0:
            lo = t if h[t] < h[lo] else lo
            hi = t if h[t] > h[hi] else hi
            if h[t] - h[lo] >= deadband:
                direction, extremes, cand = 1, [lo], t
            elif h[hi] - h[t] >= deadband:
                direction, extremes, cand = -1, [hi], t
        elif direction * (h[t] - h[cand]) > 0:
            cand = t
        elif direction * (h[cand] - h[t]) >= deadband:
            extremes.append(cand)
            direction, cand = -direction, t
    if direction == 0:
        return []
    extremes.append(cand)
    return list(itertools.pairwise(extremes))


def turns(heading_rad: np.ndarray, fps: float, deadband_deg: float = TURN_JITTER_DEADBAND_DEG,
          hold_s: float = TURN_HOLD_S) -> list[Turn]:
    """The turns of an unwrapped heading (T,) radians: maximal episodes of same-sign rotation.

    Reversals under `deadband_deg` are ignored (zigzag filter), a leg is split in the middle of
    every hold, where the heading stays within `deadband_deg` for `hold_s` (the body walks
    straight between two turns), and pieces turning less than `deadband_deg` are left out.
    """
    h = np.degrees(np.asarray(heading_rad, dtype=float))
    hold = max(1, round(hold_s * fps))
    out = []
    for a, b in _monotone_legs(h, deadband_deg):
        seg = h[a:b + 1]
        n = len(seg)
        steady = np.zeros(n, bool)
        for s in range(n - hold):
            if abs(seg[s + hold] - seg[s]) < deadband_deg:
                steady[s:s + hold + 1] = True
        # Split at the middle of every hold; a piece that turns less than the deadband is jitter.
        edges = np.flatnonzero(np.diff(np.concatenate([[0], steady.astype(int), [0]])))
        cuts = sorted({0, n - 1, *((s + e - 1) // 2 for s, e in zip(edges[::2], edges[1::2]))})
        for s, e in itertools.pairwise(cuts):
            if abs(seg[e] - seg[s]) >= deadband_deg:
                out.append(Turn(int(a + s), int(a + e), float(seg[e] - seg[s])))
    return out


# --- pelvis, carry, freezes ------------------------------------------------------------------------


def pelvis_vertical_accel_walking(pelvis: np.ndarray, fps: float,
                                  min_speed_mps: float = WALKING_MIN_SPEED_MPS) -> np.ndarray:
    """|d^2 z / dt^2| (N,) m/s^2 of the pelvis at the frames it walks (horizontal speed over
    `min_speed_mps`): central second differences at `fps`, no smoothing. pelvis (T, 3)."""
    p = np.asarray(pelvis, dtype=float)
    if len(p) < 3:
        return np.zeros(0)
    acc = np.abs(p[2:, 2] - 2.0 * p[1:-1, 2] + p[:-2, 2]) * fps * fps
    walking = horizontal_speed(p, fps)[1:-1] > min_speed_mps
    return acc[walking]


def freezes(joints: np.ndarray, fps: float, max_speed_mps: float = FREEZE_JOINT_SPEED_MPS,
            min_s: float = FREEZE_MIN_S) -> list[tuple[int, int]]:
    """Full freezes: frame ranges [first, last] over which every joint of `joints` (T, J, 3) moves
    slower than `max_speed_mps` between consecutive frames, lasting at least `min_s` (last - first
    frame steps at `fps`)."""
    j = np.asarray(joints, dtype=float)
    if len(j) < 2:
        return []
    still = (np.linalg.norm(np.diff(j, axis=0), axis=-1).max(axis=1) * fps) < max_speed_mps  # (T-1,)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    min_steps = min_s * fps - 1e-9
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2]) if e - s >= min_steps]


def fingertip_gaps(tips: np.ndarray, tip_radius: np.ndarray, sdf, obj_trans: np.ndarray,
                   obj_rot: np.ndarray) -> np.ndarray:
    """Gap (T, F) metres, >= 0, from each fingertip's skin to an object's surface (0 touching or inside).

    tips: (T, F, 3) world centres of the distal capsules' end spheres (body.hand.finger_tips);
    tip_radius: (F,) their radii; sdf: object-frame signed distance, positive outside;
    obj_trans (T, 3), obj_rot (T, 3, 3) the object's pose.
    """
    tips = np.asarray(tips, dtype=float)
    R = np.asarray(obj_rot, dtype=float)
    local = np.einsum("tji,tfj->tfi", R, tips - np.asarray(obj_trans, dtype=float)[:, None])
    return np.maximum(0.0, sdf(local) - np.asarray(tip_radius, dtype=float))


def closest_fingertips_gap(gaps: np.ndarray, k: int = FINGERTIPS_IN_GAP) -> np.ndarray:
    """Per frame (T,) the mean of the `k` smallest fingertip gaps of `gaps` (T, F)."""
    g = np.sort(np.asarray(gaps, dtype=float), axis=-1)
    return g[..., :k].mean(axis=-1)


def _level_hull(points: np.ndarray) -> np.ndarray:
    """The corners (k, 2) of the convex hull of level points (n, 2): all of them when there are at
    most two distinct ones, the two ends when they lie on one line."""
    from scipy.spatial import ConvexHull

    pts = np.unique(np.round(np.asarray(points, float), 9), axis=0)
    if len(pts) <= 2:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]
    except RuntimeError:  # scipy.spatial.QhullError: the points lie on one line
        d = pts - pts.mean(axis=0)
        s = d @ np.linalg.svd(d, full_matrices=False)[2][0]
        return pts[[int(np.argmin(s)), int(np.argmax(s))]]


def carry_hand_load(weight_n: float, com: np.ndarray, grip: np.ndarray,
                    support: np.ndarray | None = None) -> tuple[float, float]:
    """(force N, torque N m): the vertical force and the level moment about `grip` the hands must
    give to hold an object of weight `weight_n` whose centre of mass is `com` ((3,) world points,
    only x and y used) while it rests on the floor at `support` ((k, 3) or (k, 2) world points;
    None or empty: it does not).

    Without support the hands carry it all: W and W |level(com - grip)|. With support the floor
    pushes up with N_i >= 0 at the support points, sum N <= W (the hands do not push down),
    chosen to leave the hands the least moment: N = argmin || W (c - g) - sum_i N_i (p_i - g) ||
    (level offsets from the grip g; c the centre of mass), solved by scipy.optimize.nnls on the
    corners of the support's level convex hull (the same loads as all its points). force =
    W - sum N, torque = that least moment. Where several loads leave the same least moment (a
    patch of support, not a point or a line: an object lying flat on the floor), the one where the
    hands carry the least is taken (flat on the floor, under its centre of mass: 0 N, 0 N m).
    """
    from scipy.optimize import nnls

    W = float(weight_n)
    b = np.asarray(com, float)[:2] - np.asarray(grip, float)[:2]
    if support is None or len(support) == 0:
        return W, W * float(np.linalg.norm(b))
    P = _level_hull(np.asarray(support, float)[:, :2]) - np.asarray(grip, float)[:2]  # (k, 2)
    k = len(P)
    # Unknowns w = N / W (k) and the hands' share s, all >= 0: moment rows P^T w = c - g, a heavy
    # row sum w + s = 1, a light row s = 0 (the tie-break).
    A = np.zeros((4, k + 1))
    A[:2, :k] = P.T
    A[2, :] = _LOAD_SUM_ROW_WEIGHT
    A[3, k] = _LOAD_TIE_ROW_WEIGHT
    sol, _ = nnls(A, np.array([b[0], b[1], _LOAD_SUM_ROW_WEIGHT, 0.0]))
    w = sol[:k]
    if w.sum() > 1.0:  # the heavy row holds it to within ~1e-6 of the weight: make it exact
        w = w / w.sum()
    return W * (1.0 - float(w.sum())), W * float(np.linalg.norm(b - P.T @ w))


# --- who holds what ------------------------------------------------------------------------------


def held_objects(motion) -> np.ndarray:
    """Per frame and hand (T, 2) the index into motion.object_names of the object that hand holds,
    -1 for none: a hand holds its interaction segment's object over the frames of that segment's
    contact phase where `contacts` labels the hand in contact."""
    T = motion.num_frames
    out = np.full((T, 2), -1, dtype=int)
    labelled = np.asarray(motion.contacts)[:, :2] > 0.5
    names = list(motion.object_names)
    for seg in motion.segments or []:
        if seg.get("kind") != "interaction" or seg.get("object") not in names:
            continue
        i = names.index(seg["object"])
        for c, side in enumerate(SIDES):
            span = (seg.get("contact_phases") or {}).get(side, {}).get("contact")
            if span is None:
                continue
            a, b = max(0, int(span[0])), min(T, int(span[1]))
            frames = np.arange(a, b)
            out[frames[labelled[a:b, c]], c] = i
    return out


# --- the summary -----------------------------------------------------------------------------------


@dataclass
class Naturalness:
    """Every naturalness figure of one motion (metres, degrees, seconds, m/s^2 as named).

    NaN means not measured: nothing held (carry heights, fingertip gaps) or no walking frame
    (pelvis acceleration). `where`: figure -> where its worst case is, a dict with some of "part"
    (a capsule of body.skeleton.CAPSULE_TABLE, or the carried object), "object" (the furniture),
    "frame", "frames" ([first, last]) and "rotation_deg".
    """

    num_frames: int
    fps: float
    body_furniture_depth_max_m: float = 0.0
    carried_object_furniture_depth_max_m: float = 0.0
    body_held_object_depth_max_m: float = 0.0
    body_floor_depth_max_m: float = 0.0
    body_wall_depth_max_m: float = 0.0
    object_wall_depth_max_m: float = 0.0
    turn_excess_max_deg: float = 0.0
    turns_over_180_deg: int = 0
    turn_in_place_frame_fraction: float = 0.0
    pelvis_vertical_accel_p95_walking_mps2: float = float("nan")
    carry_object_height_mean_frac: float = float("nan")
    carry_object_height_max_frac: float = float("nan")
    carry_wrist_height_mean_frac: float = float("nan")
    carry_wrist_height_max_frac: float = float("nan")
    # Over the carrying frames (held and walking), carry_hand_load at the grip (the holding
    # wrists' midpoint): the level moment (N m) and the vertical force (N) the hands give to hold
    # the object, the floor taking what it can where the object rests on it (vertices within
    # FLOOR_SUPPORT_M of the floor); max and mean, no bounds.
    carry_hand_torque_max_nm: float = float("nan")
    carry_hand_torque_mean_nm: float = float("nan")
    carry_hand_force_max_n: float = float("nan")
    carry_hand_force_mean_n: float = float("nan")
    freeze_count: int = 0
    freeze_total_s: float = 0.0
    freeze_fraction: float = 0.0
    fingertip_gap_holding_m: float = float("nan")
    fingertip_gap_p95_m: float = float("nan")
    fingertip_gap_mean_m: float = float("nan")
    where: dict[str, dict] = field(default_factory=dict)
    # Per frame (T,) metres: "body_furniture_depth_m" (deepest body part in any furniture) and
    # "carried_object_furniture_depth_m" (deepest held-object point in other furniture).
    per_frame: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def figures(self) -> dict[str, float]:
        """Every figure by name (floats), without `where` and `per_frame`."""
        skip = ("where", "per_frame", "num_frames", "fps")
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__ if k not in skip}


def describe_where(where: dict | None) -> str:
    """A short text of a Naturalness.where entry: "left_forearm in chair at frame 12"."""
    if not where:
        return ""
    text = " in ".join(str(where[k]) for k in ("part", "object") if k in where)
    if "frame" in where:
        text += f" at frame {where['frame']}"
    if "frames" in where:
        text += f"frames {where['frames'][0]}-{where['frames'][1]}"
    if "rotation_deg" in where:
        text += f" ({where['rotation_deg']:+.0f} deg)"
    return text.strip()


def _foot_spheres(sph: BodySpheres) -> np.ndarray:
    """(P,) True for the spheres of the heel, sole and toe capsules."""
    feet = {sph.names.index(f"{s}_{p}") for s in SIDES for p in ("heel", "sole", "toes")}
    return np.isin(sph.capsule, sorted(feet))


def wall_depths(room, centres: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """How deep (metres, >= 0) spheres at `centres` (T, P, 3) of `radius` (P,) reach through the
    walls of `room` (a shapely Polygon, the floor outline): radius minus the centre's distance
    inside the outline (plus that distance where the centre is outside), at least 0."""
    import shapely

    c = np.asarray(centres, float)
    x, y = c[..., 0].ravel(), c[..., 1].ravel()
    inside = shapely.contains_xy(room, x, y)
    dist = shapely.distance(room.exterior, shapely.points(x, y))
    signed = np.where(inside, dist, -dist).reshape(c.shape[:-1])
    return np.maximum(np.asarray(radius, float)[None, :] - signed, 0.0)


def _deepest(depth: np.ndarray) -> tuple[float, int, int]:
    """(max depth, frame, column) of a (T, P) depth array."""
    if depth.size == 0:
        return 0.0, -1, -1
    t, p = np.unravel_index(int(np.argmax(depth)), depth.shape)
    return float(depth[t, p]), int(t), int(p)


def _held_surface(geometry) -> np.ndarray:
    """Object-frame points (N, 3) on a held object's surface: area-uniform samples plus vertices."""
    from hoigen.scene.mesh import sample_surface

    def build() -> np.ndarray:
        pts, _ = sample_surface(geometry.mesh, HELD_OBJECT_SURFACE_SAMPLES, seed=0)
        return np.concatenate([pts, np.asarray(geometry.mesh.vertices, dtype=float)])

    return geometry.derived(("naturalness_surface", HELD_OBJECT_SURFACE_SAMPLES), build)


def _centre_of_mass(geometry) -> np.ndarray:
    """Object-frame centre of mass (3,) of an object of uniform density: its mesh's volume centre
    where the mesh is closed, else its surface's area centre."""
    def build() -> np.ndarray:
        mesh = geometry.mesh
        return np.asarray(mesh.center_mass if mesh.is_volume else mesh.centroid, float)

    return geometry.derived(("naturalness_centre_of_mass",), build)


def motion_naturalness(motion, body, scene=None) -> Naturalness:
    """All naturalness figures of `motion` (io.motion.Motion) on `body` (BodyModel).

    scene: the scene.schema.Scene the motion happens in (None: no furniture); objects among
    motion.object_names follow their tracks (objects already moved stand where they were put),
    the others stand at their scene pose. The floor is never furniture. An object held by a hand
    (held_objects) is not furniture at that frame; body parts other than the hands inside it are
    reported apart (body_held_object_depth_max_m, no bound). body_floor_depth_max_m: the deepest
    body sphere below the floor, the feet's (heel, sole, toes) left to quality's foot height.
    """
    from hoigen.body.hand import finger_tips
    from hoigen.scene.objects import object_geometry, pose_matrix

    fps = float(motion.fps)
    T = motion.num_frames
    nat = Naturalness(num_frames=T, fps=fps)
    if T == 0:
        return nat
    joints, G = body.fk(motion.trans.astype(float), motion.root_orient.astype(float),
                        motion.pose_body.astype(float), motion.pose_hand.astype(float))
    joints, G = np.asarray(joints, float), np.asarray(G, float)
    pelvis = joints[:, 0]
    speed = horizontal_speed(pelvis, fps)

    # Turning.
    heading = heading_yaw(motion.root_orient)
    nat.turn_in_place_frame_fraction = turn_in_place_fraction(heading, pelvis, fps)
    found = turns(heading, fps)
    if found:
        worst = max(found, key=lambda tr: tr.excess_deg)
        nat.turn_excess_max_deg = worst.excess_deg
        nat.turns_over_180_deg = sum(1 for tr in found if abs(tr.rotation_deg) > 180.0)
        nat.where["turn_excess_max_deg"] = {"frames": [worst.start, worst.end],
                                            "rotation_deg": round(worst.rotation_deg, 1)}

    # Pelvis while walking.
    acc = pelvis_vertical_accel_walking(pelvis, fps)
    if len(acc):
        nat.pelvis_vertical_accel_p95_walking_mps2 = float(np.percentile(acc, PELVIS_ACCEL_PERCENTILE))

    # Freezes.
    fr = freezes(joints, fps)
    nat.freeze_count = len(fr)
    nat.freeze_total_s = float(sum(e - s for s, e in fr) / fps)
    nat.freeze_fraction = nat.freeze_total_s / max((T - 1) / fps, 1e-9)
    if fr:
        s, e = max(fr, key=lambda f: f[1] - f[0])
        nat.where["freeze_total_s"] = {"frames": [s, e]}  # the longest

    # Objects: the motion's tracks, or the scene pose of an object the motion does not carry.
    geoms: dict = {}
    names = list(motion.object_names)
    held = held_objects(motion)  # (T, 2)
    tracks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for obj in (scene.objects if scene is not None else []):
        n = obj.name
        geoms[n] = object_geometry(scene, obj)
        if n in names:
            i = names.index(n)
            tracks[n] = (motion.object_trans[i].astype(float), motion.object_rot[i].astype(float))
        else:
            m = pose_matrix(obj.position, np.radians(float(obj.yaw)))
            tracks[n] = (np.repeat(m[None, :3, 3], T, 0), np.repeat(m[None, :3, :3], T, 0))
    held_by_name = {n: np.zeros(T, bool) for n in tracks}
    for c in range(2):
        for i in np.unique(held[:, c]):
            if i >= 0 and names[i] in held_by_name:
                held_by_name[names[i]] |= held[:, c] == i

    # Body into furniture.
    sph = body_spheres(body)
    centres = points_world(sph.centres, sph.joint, joints, G)  # (T, P, 3)
    best = (0.0, -1, -1, "")
    best_held = (0.0, -1, -1, "")
    not_hand = sph.hand < 0
    body_per_frame = np.zeros(T)
    for n, (tr, rot) in tracks.items():
        g = geoms[n]
        free = ~held_by_name[n]
        depth = sphere_depths(centres, sph.radius, g.sdf, g.mesh.bounds, tr, rot, active=free[:, None])
        body_per_frame = np.maximum(body_per_frame, depth.max(axis=1, initial=0.0))
        d, t, p = _deepest(depth)
        if d > best[0]:
            best = (d, t, p, n)
        if held_by_name[n].any():
            active = held_by_name[n][:, None] & not_hand[None, :]
            d, t, p = _deepest(sphere_depths(centres, sph.radius, g.sdf, g.mesh.bounds, tr, rot, active=active))
            if d > best_held[0]:
                best_held = (d, t, p, n)
    nat.body_furniture_depth_max_m = best[0]
    nat.per_frame["body_furniture_depth_m"] = body_per_frame
    if best[1] >= 0:
        nat.where["body_furniture_depth_max_m"] = {"part": sph.names[sph.capsule[best[2]]], "object": best[3],
                                                   "frame": best[1]}
    nat.body_held_object_depth_max_m = best_held[0]
    if best_held[1] >= 0:
        nat.where["body_held_object_depth_max_m"] = {"part": sph.names[sph.capsule[best_held[2]]],
                                                     "object": best_held[3], "frame": best_held[1]}

    # Body through the floor (the feet have their own bound: quality's min_foot_height_m).
    legs = ~_foot_spheres(sph)
    d, t, p = _deepest(np.maximum(FLOOR_Z - (centres[:, legs, 2] - sph.radius[legs]), 0.0))
    nat.body_floor_depth_max_m = d
    if d > 0.0:
        nat.where["body_floor_depth_max_m"] = {"part": sph.names[sph.capsule[legs][p]], "frame": t}

    # Body through the walls: how far a body sphere reaches beyond the room's outline.
    if scene is not None:
        outline = scene.room.outline()
        d, t, p = _deepest(wall_depths(outline, centres, sph.radius))
        nat.body_wall_depth_max_m = d
        if d > 0.0:
            nat.where["body_wall_depth_max_m"] = {"part": sph.names[sph.capsule[p]], "frame": t}
        # ... and a moved object (a tipped table pushed round a corner swinging its far end out
        # through the wall): its surface points beyond the outline, at the frames it has moved.
        best = (0.0, -1, "")
        for n, (tr, rot) in tracks.items():
            if n not in names:
                continue
            moved = np.flatnonzero((np.abs(tr - tr[:1]).max(axis=1) > 1e-4)
                                   | (np.abs(rot - rot[:1]).reshape(T, -1).max(axis=1) > 1e-4))
            if not len(moved):
                continue
            surf = _held_surface(geoms[n])
            pts = np.einsum("tij,pj->tpi", rot[moved], surf) + tr[moved, None]
            d, t, _ = _deepest(wall_depths(outline, pts, np.zeros(len(surf))))
            if d > best[0]:
                best = (d, int(moved[t]), n)
        nat.object_wall_depth_max_m = best[0]
        if best[1] >= 0:
            nat.where["object_wall_depth_max_m"] = {"part": best[2], "frame": best[1]}

    # Held objects into furniture, carry heights and fingertips.
    best = (0.0, -1, "", "")
    carried_per_frame = np.zeros(T)
    for n, mask in held_by_name.items():
        frames = np.flatnonzero(mask)
        if not len(frames):
            continue
        g = geoms[n]
        tr, rot = tracks[n]
        surf = _held_surface(g)
        pts = np.einsum("tij,pj->tpi", rot[frames], surf) + tr[frames, None]
        for m, (otr, orot) in tracks.items():
            if m == n:
                continue
            free = ~held_by_name[m][frames]
            depth = sphere_depths(pts, np.zeros(len(surf)), geoms[m].sdf, geoms[m].mesh.bounds, otr[frames],
                                  orot[frames], active=free[:, None])
            carried_per_frame[frames] = np.maximum(carried_per_frame[frames], depth.max(axis=1, initial=0.0))
            d, t, _ = _deepest(depth)
            if d > best[0]:
                best = (d, int(frames[t]), n, m)
    nat.carried_object_furniture_depth_max_m = best[0]
    nat.per_frame["carried_object_furniture_depth_m"] = carried_per_frame
    if best[1] >= 0:
        nat.where["carried_object_furniture_depth_max_m"] = {"part": best[2], "object": best[3], "frame": best[1]}

    holding = held >= 0
    carrying = holding.any(axis=1) & (speed > WALKING_MIN_SPEED_MPS)
    if carrying.any():
        frames = np.flatnonzero(carrying)
        obj_h, wrist_h, torque, force = [], [], [], []
        for t in frames:
            i = held[t, 0] if held[t, 0] >= 0 else held[t, 1]
            n = names[i]
            if n not in geoms:
                continue
            lo, hi = geoms[n].mesh.bounds
            R, p = motion.object_rot[i, t].astype(float), motion.object_trans[i, t].astype(float)
            centre = p + R @ (0.5 * (lo + hi))
            obj_h.append(centre[2] - FLOOR_Z)
            grip = np.mean([joints[t, WRIST[s]] for c, s in enumerate(SIDES) if holding[t, c]], axis=0)
            wrist_h.append(grip[2] - FLOOR_Z)
            # What the hands give at the grip (the wrists' midpoint): the weight m g at the centre
            # of mass (uniform density), less what the floor takes at the object's vertices within
            # FLOOR_SUPPORT_M of it (upward forces >= 0, at most the weight in all, leaving the
            # hands the least level moment about the grip; none there: the hands carry it all,
            # m g x the level distance from the grip to the centre of mass). carry_hand_load.
            com = p + R @ _centre_of_mass(geoms[n])
            verts = np.asarray(geoms[n].mesh.vertices, float) @ R.T + p
            support = verts[verts[:, 2] <= FLOOR_Z + FLOOR_SUPPORT_M]
            f, tq = carry_hand_load(float(geoms[n].mass_kg) * G_MPS2, com, grip, support)
            force.append(f)
            torque.append(tq)
        if torque:
            nat.carry_hand_torque_max_nm = float(np.max(torque))
            nat.carry_hand_torque_mean_nm = float(np.mean(torque))
            nat.carry_hand_force_max_n = float(np.max(force))
            nat.carry_hand_force_mean_n = float(np.mean(force))
        if obj_h:
            H = float(body.height_m)
            nat.carry_object_height_mean_frac = float(np.mean(obj_h) / H)
            nat.carry_object_height_max_frac = float(np.max(obj_h) / H)
            nat.carry_wrist_height_mean_frac = float(np.mean(wrist_h) / H)
            nat.carry_wrist_height_max_frac = float(np.max(wrist_h) / H)

    per_frame, all_gaps = [], []
    for c, side in enumerate(SIDES):
        tips = finger_tips(body, joints, G, side)  # (T, 5, 3)
        tip_r = np.array([float(body.capsules.radius[body.capsules.index(f"{side}_{f}3")]) for f in FINGER_NAMES])
        for i in np.unique(held[:, c]):
            if i < 0 or names[i] not in geoms:
                continue
            frames = np.flatnonzero(held[:, c] == i)
            gaps = fingertip_gaps(tips[frames], tip_r, geoms[names[i]].sdf, motion.object_trans[i, frames].astype(float),
                                  motion.object_rot[i, frames].astype(float))
            per_frame.append(closest_fingertips_gap(gaps))
            all_gaps.append(gaps.ravel())
    if per_frame:
        per_frame_all, gaps_all = np.concatenate(per_frame), np.concatenate(all_gaps)
        nat.fingertip_gap_holding_m = float(np.median(per_frame_all))
        nat.fingertip_gap_p95_m = float(np.percentile(gaps_all, FINGERTIP_GAP_PERCENTILE))
        nat.fingertip_gap_mean_m = float(gaps_all.mean())
    return nat
