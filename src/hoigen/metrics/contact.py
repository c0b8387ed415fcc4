"""Hand-object and object-scene metrics: penetration and gap, contact labels and their scores,
objects moving without a hand on them, objects resting on their support, goal pose errors.

Pure functions on numpy arrays. Object poses are `object_trans: (T, 3)` metres (the object frame's
origin, the bottom-centre) and `object_rot: (T, 3, 3)` object-to-world rotations.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from hoigen.conventions import FLOOR_Z, HAND_CONTACT_DISTANCE_M, WRIST
from hoigen.geometry.rotations import wrap_angle, yaw_from_matrix
from hoigen.metrics.bounds import QUALITY_BOUNDS, meets_bound
from hoigen.metrics.motion import Violation, rotation_angle
from hoigen.scene.mesh import signed_distance

# An object counts as moving between two frames when its origin moves more than this or it turns
# by more than OBJECT_STILL_ROTATION_RAD (well above float noise, well below any real motion).
OBJECT_STILL_TRANSLATION_M = 1e-4
OBJECT_STILL_ROTATION_RAD = 1e-3


def to_object_frame(points_world: np.ndarray, object_trans: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """Points (T, N, 3) in world coordinates expressed in the object frame of each frame."""
    p = np.asarray(points_world, dtype=float) - np.asarray(object_trans, dtype=float)[:, None, :]
    return np.einsum("tji,tnj->tni", np.asarray(object_rot, dtype=float), p)  # R^T (p - t)


def posed_vertices(vertices: np.ndarray, object_trans: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """Object-frame vertices (V, 3) posed at every frame: (T, V, 3) world."""
    v = np.asarray(vertices, dtype=float)
    return np.einsum("tij,vj->tvi", np.asarray(object_rot, dtype=float), v) + np.asarray(object_trans)[:, None, :]


# Hand points further than this outside the object's bounding box cannot penetrate it; palm
# points further than GAP_EXACT_WITHIN_M get a lower bound (their box distance) as their gap.
PENETRATION_BOX_MARGIN_M = 0.01
GAP_EXACT_WITHIN_M = 0.10


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance (...) from points (..., 3) to an axis-aligned box (0 inside): a lower bound of the sdf."""
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=-1)


def hand_object_distances(hand_points_world: np.ndarray, palm_mask: np.ndarray, object_mesh: trimesh.Trimesh,
                          object_trans: np.ndarray, object_rot: np.ndarray,
                          signed_distance_fn=signed_distance) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame penetration depth and gap (metres, both >= 0) of a hand against an object.

    hand_points_world: (T, N, 3) hand surface points (body.hand.hand_points_world); palm_mask:
    (N,) bool, the points that touch the object in a grasp; object_mesh: object-frame mesh;
    object_trans (T, 3), object_rot (T, 3, 3) its poses. The points go into the object frame
    and scene.mesh.signed_distance (positive outside) is evaluated there:
    penetration[t] = max over all hand points of -sdf (0 when no point is inside);
    gap[t] = min over palm points of sdf, clipped at 0 (exact up to GAP_EXACT_WITHIN_M; beyond,
    the distance to the object's bounding box, a lower bound). Only points near the object's
    bounding box are evaluated exactly, so a long clip costs little where the hand is far away.
    signed_distance_fn(mesh, points (M, 3)) -> (M,) may replace the default (same sign convention).
    """
    local = to_object_frame(hand_points_world, object_trans, object_rot)  # (T, N, 3)
    T, N, _ = local.shape
    palm = np.asarray(palm_mask, dtype=bool)
    lo, hi = np.asarray(object_mesh.bounds[0], float), np.asarray(object_mesh.bounds[1], float)
    box = _box_distance(local, lo, hi)  # (T, N)
    exact = box < max(PENETRATION_BOX_MARGIN_M, GAP_EXACT_WITHIN_M)
    exact &= (box < PENETRATION_BOX_MARGIN_M) | palm[None, :]
    sdf = box.copy()  # lower bound everywhere, exact where evaluated
    if exact.any():
        sdf[exact] = signed_distance_fn(object_mesh, local[exact])
    penetration = np.maximum(-sdf.min(axis=1), 0.0)
    gap = np.maximum(sdf[:, palm].min(axis=1), 0.0) if palm.any() else np.full(T, np.inf)
    return penetration, gap


def contact_labels_from_kinematics(left_hand_points: np.ndarray, right_hand_points: np.ndarray,
                                   object_vertices: np.ndarray, object_trans: np.ndarray, object_rot: np.ndarray,
                                   threshold_m: float = HAND_CONTACT_DISTANCE_M) -> np.ndarray:
    """Hand contact labels (T, 2) bool [left, right] by the CHOIS rule.

    A hand is in contact when its minimum distance to the object's vertices is under
    `threshold_m` (5 cm). left/right_hand_points: (T, N, 3) world points of each hand (CHOIS uses
    one point per hand, the wrist / hand joint: pass (T, 1, 3)); object_vertices: (V, 3) object frame.
    """
    tree = cKDTree(np.asarray(object_vertices, dtype=float))
    out = []
    for pts in (left_hand_points, right_hand_points):
        local = to_object_frame(pts, object_trans, object_rot)
        d, _ = tree.query(local.reshape(-1, 3))
        out.append(d.reshape(local.shape[:2]).min(axis=1) < threshold_m)
    return np.stack(out, axis=1)


def contact_precision_recall_f1(predicted: np.ndarray, reference: np.ndarray) -> tuple[float, float, float]:
    """Frame-level contact precision, recall and F1 (CHOIS).

    predicted, reference: (T,) or (T, k) labels; with k columns a frame is in contact when any
    column is (either hand). As CHOIS: precision is 0 when nothing is predicted, recall is 0 when
    the reference has no contact, F1 is 0 when both are 0.
    """
    p = np.asarray(predicted) > 0.5
    r = np.asarray(reference) > 0.5
    if p.ndim == 2:
        p = p.any(axis=1)
    if r.ndim == 2:
        r = r.any(axis=1)
    tp = int(np.sum(p & r))
    fp = int(np.sum(p & ~r))
    fn = int(np.sum(~p & r))
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


def object_step_motion(object_trans: np.ndarray, object_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step motion of an object: translation (T-1,) metres and rotation angle (T-1,) radians."""
    t = np.asarray(object_trans, dtype=float)
    R = np.asarray(object_rot, dtype=float)
    dt = np.linalg.norm(np.diff(t, axis=0), axis=-1)
    return dt, rotation_angle(np.einsum("tba,tbc->tac", R[:-1], R[1:]))


def object_moves_only_in_contact(object_trans: np.ndarray, object_rot: np.ndarray, hand_contacts: np.ndarray,
                                 tol_m: float = OBJECT_STILL_TRANSLATION_M,
                                 tol_rad: float = OBJECT_STILL_ROTATION_RAD) -> np.ndarray:
    """Frames (F,) t where the object moves from t-1 to t while no hand touches it at t-1 nor t.

    hand_contacts: (T,) or (T, k) labels (e.g. contacts[:, :2]); any column counts. An empty
    result means the object only ever moves while held.
    """
    c = np.asarray(hand_contacts) > 0.5
    if c.ndim == 2:
        c = c.any(axis=1)
    dt, da = object_step_motion(object_trans, object_rot)
    moving = (dt > tol_m) | (da > tol_rad)
    unheld = ~c[1:] & ~c[:-1]
    return np.flatnonzero(moving & unheld) + 1


def object_bottom_heights(object_vertices: np.ndarray, object_trans: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """Height (T,) metres of the lowest vertex of the posed object at every frame."""
    v = np.asarray(object_vertices, dtype=float)
    R = np.asarray(object_rot, dtype=float)
    z = np.einsum("tj,vj->tv", R[:, 2, :], v) + np.asarray(object_trans, dtype=float)[:, 2:3]
    return z.min(axis=1)


def object_resting_error(object_mesh_or_vertices, object_trans: np.ndarray, object_rot: np.ndarray,
                         support_height_m, rest_mask: np.ndarray | None = None) -> np.ndarray:
    """|bottom height - support height| (R,) metres at the rest frames of an object.

    object_mesh_or_vertices: trimesh or (V, 3) object-frame vertices; support_height_m: float or
    (T,) height of what the object should stand on (0 for the floor, a table top's z);
    rest_mask: (T,) bool frames where the object is resting (default all). A floating object
    (bottom above) and a sunken one (bottom below) both count.
    """
    v = object_mesh_or_vertices.vertices if isinstance(object_mesh_or_vertices, trimesh.Trimesh) \
        else object_mesh_or_vertices
    bottom = object_bottom_heights(v, object_trans, object_rot)
    err = np.abs(bottom - np.broadcast_to(np.asarray(support_height_m, dtype=float), bottom.shape))
    return err if rest_mask is None else err[np.asarray(rest_mask, dtype=bool)]


def goal_pose_error(final_trans: np.ndarray, final_rot: np.ndarray, goal_position: np.ndarray,
                    goal_yaw_rad: float) -> tuple[float, float]:
    """(position error metres, yaw error degrees) of an object's final pose against its goal.

    final_trans: (3,) object origin; final_rot: (3, 3); goal_position: (3,) or (2,) (then only
    xy is compared); goal_yaw_rad: scene yaw of the goal. The yaw error is wrapped to [0, 180].
    """
    goal = np.asarray(goal_position, dtype=float)
    pos_err = float(np.linalg.norm(np.asarray(final_trans, dtype=float)[: len(goal)] - goal))
    yaw = float(yaw_from_matrix(np.asarray(final_rot, dtype=float)))
    return pos_err, float(abs(np.degrees(wrap_angle(yaw - goal_yaw_rad))))


# --- one summary for a whole motion ---------------------------------------------------------------

# The quality bounds on procedural / synthesized motion.
MAX_FOOT_SLIDE_M_PER_CONTACT_FRAME = QUALITY_BOUNDS["foot_slide_m_per_contact_frame"][1]
MIN_FOOT_HEIGHT_M = QUALITY_BOUNDS["min_foot_height_m"][1]


@dataclass
class MotionQuality:
    """Every quality figure of one motion (metres, radians, m/s unless a name says otherwise).

    foot_slide_m_per_contact_frame: metrics.motion.foot_slide_per_contact_frame with the
    motion's own foot labels; foot_skating_chois: the FS score of the paper's tables;
    min_foot_height_m: lowest heel / ball / toe point (posture.foot_world_points) at any frame;
    h_feet_m: H_feet; joint_speed_violations / angular_speed_violations: frames where a joint
    moves faster than a human can (metrics.motion tables); max_joint_speed_ratio: the highest
    speed / limit. Object figures (NaN / empty without objects): hand_penetration_max_m and
    hand_penetration_mean_m (per-frame deepest hand point inside any object, max and mean over
    frames); contact_gap_mean_m / contact_gap_max_m: palm-to-nearest-object gap over frames a
    hand is labelled in contact; contact_label_f1: the hand labels against the CHOIS 5 cm rule
    on the wrists (NaN when neither ever shows contact); unheld_object_motion: object -> frames
    it moves while no hand touches it; resting_error_max_m: worst |bottom - support| of a
    resting (still, untouched) object, the support being the floor or another object's top
    under it, whichever is nearest in height;
    goal_errors: object -> (metres, degrees) of its final pose against a given goal.
    """

    num_frames: int
    fps: float
    foot_slide_m_per_contact_frame: float
    foot_skating_chois: float
    min_foot_height_m: float
    h_feet_m: float
    joint_speed_violations: list[Violation]
    angular_speed_violations: list[Violation]
    max_joint_speed_ratio: float
    hand_penetration_max_m: float = float("nan")
    hand_penetration_mean_m: float = float("nan")
    contact_gap_mean_m: float = float("nan")
    contact_gap_max_m: float = float("nan")
    contact_label_f1: float = float("nan")
    unheld_object_motion: dict[str, list[int]] = field(default_factory=dict)
    resting_error_max_m: float = float("nan")
    goal_errors: dict[str, tuple[float, float]] = field(default_factory=dict)

    def problems(self) -> list[str]:
        """The issue's quality bounds this motion breaks, one sentence each (empty: all met)."""
        out = []
        if not meets_bound("foot_slide_m_per_contact_frame", self.foot_slide_m_per_contact_frame):
            out.append(f"planted feet slide {self.foot_slide_m_per_contact_frame * 100:.2f} cm per contact frame "
                       f"(bound {MAX_FOOT_SLIDE_M_PER_CONTACT_FRAME * 100:.1f} cm)")
        if not meets_bound("min_foot_height_m", self.min_foot_height_m):
            out.append(f"a foot goes {-self.min_foot_height_m * 1000:.1f} mm below the floor "
                       f"(bound {-MIN_FOOT_HEIGHT_M * 1000:.0f} mm)")
        if self.joint_speed_violations:
            out.append(f"{len(self.joint_speed_violations)} joint speeds over human limits, worst "
                       f"{self.joint_speed_violations[0]}")
        if self.angular_speed_violations:
            out.append(f"{len(self.angular_speed_violations)} joint rotations over human limits, worst "
                       f"{self.angular_speed_violations[0]}")
        for name, frames in self.unheld_object_motion.items():
            if frames:
                out.append(f"{name} moves without a hand on it at {len(frames)} frames (first {frames[0]})")
        return out

    @property
    def ok(self) -> bool:
        return not self.problems()

    def as_dict(self) -> dict:
        """JSON-friendly figures (violations as counts)."""
        d = {k: v for k, v in asdict(self).items() if k not in ("joint_speed_violations", "angular_speed_violations")}
        d["joint_speed_violations"] = len(self.joint_speed_violations)
        d["angular_speed_violations"] = len(self.angular_speed_violations)
        return d


def _support_error(geometries, name: str, frames, obj_index, object_trans, object_rot, centre_xy,
                   bottom) -> np.ndarray:
    """Per frame (F,) |bottom - support| for the support nearest in height to the object's bottom
    among the floor and the posed tops of other objects whose polygon holds `centre_xy` (F, 2)."""
    from shapely.geometry import Point

    err = np.abs(bottom - FLOOR_Z)
    for other, geom in geometries.items():
        if other == name or other not in obj_index or geom.support is None:
            continue
        j = obj_index[other]
        cache: dict = {}
        for n, t in enumerate(frames):
            pos = object_trans[j, t]
            yaw = float(yaw_from_matrix(object_rot[j, t]))
            key = (tuple(np.round(pos, 4)), round(yaw, 4))
            if key not in cache:
                cache[key] = geom.world_support(pos, yaw)
            z, poly = cache[key]
            if abs(bottom[n] - z) < err[n] and poly.contains(Point(*centre_xy[n])):
                err[n] = abs(bottom[n] - z)
    return err


def motion_quality(motion, body, scene_geometries=None, *, goals=None,
                   signed_distance_fn=signed_distance) -> MotionQuality:
    """All quality figures of `motion` (hoigen.io.motion.Motion) on `body` (BodyModel).

    scene_geometries: name -> scene.objects.ObjectGeometry for the motion's objects (those
    missing are skipped); goals: name -> (goal position (3,), goal yaw radians) for goal_errors.
    Body figures use the FK of the motion's parameters (float64).
    """
    from hoigen.body.hand import hand_points, hand_points_world
    from hoigen.body.skeleton import params_to_local_rotmats
    from hoigen.metrics.motion import (
        HUMAN_JOINT_SPEED_LIMITS_MPS,
        angular_speed_violations,
        foot_skating_chois,
        foot_slide_per_contact_frame,
        h_feet,
        joint_speed_violations,
        joint_speeds,
    )
    from hoigen.procedural.posture import foot_world_points

    fps = float(motion.fps)
    trans = np.asarray(motion.trans, dtype=float)
    root = np.asarray(motion.root_orient, dtype=float)
    pb = np.asarray(motion.pose_body, dtype=float)
    ph = np.asarray(motion.pose_hand, dtype=float)
    joints, G = body.fk(trans, root, pb, ph)
    joints, G = np.asarray(joints, float), np.asarray(G, float)
    contacts = np.asarray(motion.contacts, dtype=float)
    T = len(trans)
    feet = foot_world_points(body, joints, G)
    speeds = joint_speeds(joints, fps)
    q = MotionQuality(
        num_frames=T,
        fps=fps,
        foot_slide_m_per_contact_frame=foot_slide_per_contact_frame(joints, contacts),
        foot_skating_chois=foot_skating_chois(joints, fps),
        min_foot_height_m=float(feet[..., 2].min() - FLOOR_Z),
        h_feet_m=h_feet(joints),
        joint_speed_violations=joint_speed_violations(joints, fps),
        angular_speed_violations=angular_speed_violations(params_to_local_rotmats(root, pb, ph), fps),
        max_joint_speed_ratio=float((speeds / HUMAN_JOINT_SPEED_LIMITS_MPS[None, : speeds.shape[1]]).max())
        if T > 1 else 0.0,
    )
    geometries = dict(scene_geometries or {})
    names = list(motion.object_names)
    obj_index = {n: i for i, n in enumerate(names)}
    object_trans = np.asarray(motion.object_trans, dtype=float)
    object_rot = np.asarray(motion.object_rot, dtype=float)
    present = [n for n in names if n in geometries]
    hand_labels = contacts[:, :2] > 0.5
    for n in names:
        i = obj_index[n]
        q.unheld_object_motion[n] = object_moves_only_in_contact(object_trans[i], object_rot[i], hand_labels).tolist()
    if goals:
        for n, (pos, yaw) in goals.items():
            i = obj_index[n]
            q.goal_errors[n] = goal_pose_error(object_trans[i, -1], object_rot[i, -1], pos, float(yaw))
    if not present or T == 0:
        return q
    hp = {s: hand_points(body, s) for s in ("left", "right")}  # kept on the body
    pen = np.zeros(T)
    gap = {s: np.full(T, np.inf) for s in ("left", "right")}
    wrist_labels = np.zeros((T, 2), bool)
    rest_err = []
    pts = {s: hand_points_world(hp[s], joints, G) for s in ("left", "right")}
    palms = {s: hp[s].palm.cpu().numpy() for s in ("left", "right")}
    for n in present:
        i = obj_index[n]
        mesh = geometries[n].mesh
        for s in ("left", "right"):
            p, gp = hand_object_distances(pts[s], palms[s], mesh, object_trans[i], object_rot[i], signed_distance_fn)
            pen = np.maximum(pen, p)
            gap[s] = np.minimum(gap[s], gp)
        w = contact_labels_from_kinematics(joints[:, [WRIST["left"]]], joints[:, [WRIST["right"]]],
                                           mesh.vertices, object_trans[i], object_rot[i])
        wrist_labels |= w
        # Resting: still on both sides of the frame and untouched.
        dt, da = object_step_motion(object_trans[i], object_rot[i])
        moving = (dt > OBJECT_STILL_TRANSLATION_M) | (da > OBJECT_STILL_ROTATION_RAD)
        still = np.ones(T, bool)
        if T > 1:
            still[1:] &= ~moving
            still[:-1] &= ~moving
        rest = np.flatnonzero(still & ~hand_labels.any(axis=1))
        if len(rest):
            bottom = object_bottom_heights(mesh.vertices, object_trans[i, rest], object_rot[i, rest])
            err = _support_error(geometries, n, rest, obj_index, object_trans, object_rot,
                                 object_trans[i, rest, :2], bottom)
            rest_err.append(err.max())
    q.hand_penetration_max_m = float(pen.max())
    q.hand_penetration_mean_m = float(pen.mean())
    gaps = np.concatenate([gap[s][hand_labels[:, c]] for c, s in enumerate(("left", "right"))])
    gaps = gaps[np.isfinite(gaps)]
    if len(gaps):
        q.contact_gap_mean_m = float(gaps.mean())
        q.contact_gap_max_m = float(gaps.max())
    if hand_labels.any() or wrist_labels.any():
        q.contact_label_f1 = contact_precision_recall_f1(hand_labels, wrist_labels)[2]
    if rest_err:
        q.resting_error_max_m = float(max(rest_err))
    return q
