"""Interaction metrics of the paper's table that compare against ground truth or against the
object's geometry (as CHOIS's evaluation): waypoint error T_xy, object position and orientation
errors T_obj / O_obj, contact labels from kinematics, and two the paper lacks: frames where the
object moves with no hand near it, and how far the object sinks into the floor or its support.

Pure functions on numpy arrays (metres, radians); object poses are `object_trans: (T, 3)` (the
object frame's origin) and `object_rot: (T, 3, 3)` object-to-world.
"""

from __future__ import annotations

import numpy as np

from hoigen.conventions import (
    FLOOR_Z,
    HAND_CONTACT_DISTANCE_M,
    WAYPOINT_EVERY_FRAMES,
    WINDOW_FRAMES,
)

# A moved object counts as moving between two frames beyond this translation or rotation (well
# above float noise, well below any real motion: 0.1 mm, 0.06 deg).
MOVING_TRANSLATION_M = 1e-4
MOVING_ROTATION_RAD = 1e-3


def window_waypoint_frames(num_frames: int = WINDOW_FRAMES, every: int = WAYPOINT_EVERY_FRAMES) -> np.ndarray:
    """Frames of a window that carry a waypoint condition: 29, 59, 89, 119 for 120 frames."""
    return np.arange(every - 1, num_frames, every)


def waypoint_error_xy(trans: np.ndarray, reference_trans: np.ndarray, frames: np.ndarray | None = None) -> float:
    """T_xy (metres): mean xy distance of the root to the reference root at the waypoint frames.

    trans, reference_trans: (T, 3) pelvis positions of the evaluated and the ground-truth window
    (the waypoints the models are given are the ground truth's root xy at those frames).
    """
    trans = np.asarray(trans, dtype=float)
    ref = np.asarray(reference_trans, dtype=float)
    frames = window_waypoint_frames(len(ref)) if frames is None else np.asarray(frames, dtype=int)
    return float(np.linalg.norm(trans[frames, :2] - ref[frames, :2], axis=-1).mean())


def object_centres(object_trans: np.ndarray, object_rot: np.ndarray, centre_local: np.ndarray) -> np.ndarray:
    """World positions (T, 3) of a point fixed in the object (its bounding-box centre)."""
    return np.einsum("tij,j->ti", np.asarray(object_rot, float), np.asarray(centre_local, float)) + \
        np.asarray(object_trans, float)


def object_position_error(centres: np.ndarray, reference_centres: np.ndarray) -> float:
    """T_obj (metres): mean distance between the object's centre and the reference's, (T, 3) each."""
    return float(np.linalg.norm(np.asarray(centres, float) - np.asarray(reference_centres, float), axis=-1).mean())


def object_rotation_error(object_rot: np.ndarray, reference_rot: np.ndarray) -> float:
    """O_obj: mean over frames of the Frobenius norm ||R - R_ref|| of (T, 3, 3) rotations (CHOIS).

    For rotations an angle theta apart it is 2 sqrt(2) sin(theta / 2): 2 at 90 degrees.
    """
    d = np.asarray(object_rot, float) - np.asarray(reference_rot, float)
    return float(np.sqrt(np.einsum("tij,tij->t", d, d)).mean())


def hand_contact_labels(hand_points_local: dict[str, np.ndarray], surface,
                        threshold_m: float = HAND_CONTACT_DISTANCE_M) -> np.ndarray:
    """Per-hand contact labels (T, H) bool from kinematics: a hand touches when any of its points
    is within `threshold_m` of the object's surface.

    hand_points_local: side -> (T, N, 3) points of that hand in the object frame (one point per
    hand, the wrist, for CHOIS's rule); surface: metrics.hand.SurfaceDistance of the object.
    """
    out = []
    for pts in hand_points_local.values():
        p = np.asarray(pts, dtype=float)
        d = surface(p.reshape(-1, 3), threshold_m).reshape(p.shape[:2])
        out.append((d < threshold_m).any(axis=1))
    return np.stack(out, axis=1)


def object_moving(object_trans: np.ndarray, object_rot: np.ndarray, tol_m: float = MOVING_TRANSLATION_M,
                  tol_rad: float = MOVING_ROTATION_RAD) -> np.ndarray:
    """(T-1,) bool: the object moves from frame t to t+1 (translation or rotation over the tolerance)."""
    t = np.asarray(object_trans, dtype=float)
    R = np.asarray(object_rot, dtype=float)
    step = np.linalg.norm(np.diff(t, axis=0), axis=-1)
    rel = np.einsum("tba,tbc->tac", R[:-1], R[1:])
    cos = np.clip((np.einsum("tii->t", rel) - 1.0) / 2.0, -1.0, 1.0)
    # angle = 2 asin(||R_rel - I||_F / (2 sqrt 2)) is accurate near 0, unlike acos of the trace
    frob = np.sqrt(np.einsum("tij,tij->t", rel - np.eye(3), rel - np.eye(3)))
    angle = np.where(cos > 0.5, 2.0 * np.arcsin(np.clip(frob / (2.0 * np.sqrt(2.0)), 0.0, 1.0)), np.arccos(cos))
    return (step > tol_m) | (angle > tol_rad)


def unheld_motion_frames(object_trans: np.ndarray, object_rot: np.ndarray, hand_contact: np.ndarray) -> np.ndarray:
    """Frames (F,) t at which the object moves from t-1 to t while no hand touches it at t-1 nor t.

    hand_contact: (T,) or (T, H) labels from the geometry (hand_contact_labels), not the motion's
    own claims; any hand counts.
    """
    c = np.asarray(hand_contact, dtype=bool)
    if c.ndim == 2:
        c = c.any(axis=1)
    moving = object_moving(object_trans, object_rot)
    return np.flatnonzero(moving & ~c[1:] & ~c[:-1]) + 1


def floor_penetration(object_vertices: np.ndarray, object_trans: np.ndarray, object_rot: np.ndarray,
                      floor_z: float = FLOOR_Z) -> np.ndarray:
    """Depth (T,) metres of the posed object's lowest vertex below the floor (0 when above).

    The lowest point of a polyhedron is one of its vertices, so the vertices are exact here.
    """
    v = np.asarray(object_vertices, dtype=float)
    z = np.einsum("tj,vj->tv", np.asarray(object_rot, float)[:, 2, :], v) + np.asarray(object_trans, float)[:, 2:3]
    return np.maximum(floor_z - z.min(axis=1), 0.0)


def support_penetration(object_solid, object_trans: np.ndarray, object_rot: np.ndarray, support_solid) -> np.ndarray:
    """Depth (T,) metres of the object inside a static support: the vertical extent of the
    intersection of the posed object with the support (0 when they do not overlap).

    object_solid: manifold3d.Manifold in the object frame; support_solid: manifold3d.Manifold in
    the world (metrics.hand.to_manifold of a posed mesh). Frames whose boxes miss are 0 at once.
    """
    box = support_solid.bounding_box()
    sup_lo, sup_hi = np.asarray(box[:3], float), np.asarray(box[3:], float)
    obj_box = object_solid.bounding_box()
    corners = np.array([[x, y, z] for x in (obj_box[0], obj_box[3]) for y in (obj_box[1], obj_box[4])
                        for z in (obj_box[2], obj_box[5])])
    out = np.zeros(len(object_trans))
    for t in range(len(object_trans)):
        R, p = np.asarray(object_rot[t], float), np.asarray(object_trans[t], float)
        world = corners @ R.T + p
        if np.any(world.max(0) < sup_lo) or np.any(world.min(0) > sup_hi):
            continue
        inter = object_solid.transform(np.column_stack([R, p])) ^ support_solid
        if inter.is_empty():
            continue
        b = inter.bounding_box()
        out[t] = max(float(b[5] - b[2]), 0.0)
    return out
