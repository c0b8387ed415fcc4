"""Procedural fingers: close each finger from the open hand onto an object's surface, phalanx by
phalanx, and blend between the rest pose and that grasp pose before contact and after release.

The grasp search works in the object frame on a hand posed by its wrist alone (a local hand FK),
against the object's signed distance (scene.mesh.MeshSDF) restricted to the triangles near
the hand.
"""

from __future__ import annotations

import numpy as np
import trimesh

from hoigen.body.hand import HandModel, hand_frames, hand_model, hand_points_from_angles
from hoigen.body.skeleton import BodyModel
from hoigen.conventions import FINGER_NAMES, FPS, JOINTS_PER_FINGER
from hoigen.geometry.interpolation import minimum_jerk
from hoigen.scene.mesh import MeshSDF

# A phalanx "touches" the object once its closest surface point is this far from the surface.
FINGER_CONTACT_MARGIN_M = 0.001
# Flexion search: candidate angles per joint between a slight hyper-extension and the closed pose,
# then bisection steps between the last free and the first touching candidate.
FINGER_SEARCH_STEPS = 10
FINGER_BISECTION_STEPS = 4
FINGER_HYPEREXTENSION_DEG = 10.0
THUMB_HYPEREXTENSION_DEG = 40.0  # the thumb can swing well away from the palm
# Fingers blend between rest and grasp over this long before contact and after release.
FINGER_BLEND_S = 0.4
# Triangles further than this from the wrist cannot touch the hand (hand length ~0.19 m).
HAND_REACH_M = 0.26


# --- the grasp search --------------------------------------------------------------------------


def close_fingers(body: BodyModel, side: str, wrist_R: np.ndarray, wrist_t: np.ndarray,
                  mesh: trimesh.Trimesh, sdf: MeshSDF | None = None,
                  margin_m: float = FINGER_CONTACT_MARGIN_M) -> np.ndarray:
    """Grasp pose (45,) axis-angle of one hand closed onto `mesh`.

    wrist_R (3, 3), wrist_t (3,): the wrist's global rotation and position in the mesh's frame.
    Finger by finger and joint by joint from the knuckle out, the joint's flexion angle is swept
    from slightly open toward the closed reference pose until the phalanx (or one beyond it)
    comes within `margin_m` of the surface; a phalanx that never touches stays at its rest
    (relaxed) angle, so a finger beyond the object's edge does not make a fist in the air.
    """
    model = hand_model(body, side)
    sdf = sdf or MeshSDF(mesh, centre=wrist_t, radius_m=HAND_REACH_M)
    n_fingers = len(FINGER_NAMES)
    rest_angles = np.linalg.norm(model.rest_pose.reshape(15, 3), axis=1)
    angles = np.zeros(15)
    lo = -np.radians([THUMB_HYPEREXTENSION_DEG if f == "thumb" else FINGER_HYPEREXTENSION_DEG
                      for f in FINGER_NAMES])
    for k in range(JOINTS_PER_FINGER):
        joints_k = np.array([3 * f + k for f in range(n_fingers)])
        # Points that move when joint k turns: the phalanx of joint k and those beyond it.
        moved = np.zeros((n_fingers, len(model.point_joint)), bool)
        for f in range(n_fingers):
            moved[f] = model.search & np.isin(model.point_joint,
                                              [1 + 3 * f + kk for kk in range(k, JOINTS_PER_FINGER)])

        idx_f = [np.flatnonzero(moved[f]) for f in range(n_fingers)]

        def clearance(cand: np.ndarray) -> np.ndarray:
            """Min signed distance (5, C) of each finger's moved points at candidate angles (5, C)."""
            C = cand.shape[1]
            a = np.broadcast_to(angles, (n_fingers, C, 15)).copy()
            for f in range(n_fingers):
                a[f, :, joints_k[f]] = cand[f]
            G, P = hand_frames(model, a, wrist_R, wrist_t)  # (5, C, 16, ...)
            pts = []
            for f in range(n_fingers):
                pj = model.point_joint[idx_f[f]]
                pts.append((P[f][:, pj] + (G[f][:, pj] @ model.points[idx_f[f]][..., None])[..., 0]).reshape(-1, 3))
            d = sdf(np.concatenate(pts))
            out = np.empty((n_fingers, C))
            o = 0
            for f in range(n_fingers):
                n = C * len(idx_f[f])
                out[f] = d[o:o + n].reshape(C, -1).min(axis=1)
                o += n
            return out

        hi = model.closed_rad[joints_k]
        cand = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, FINGER_SEARCH_STEPS)[None]
        clear = clearance(cand)
        touching = clear <= margin_m
        for f in range(n_fingers):
            j = joints_k[f]
            if not touching[f].any():
                angles[j] = rest_angles[j]
            elif touching[f, 0]:
                # Already touching when open: flex as far as the phalanx stays outside the
                # surface; if it is inside even then, take the least penetrating angle.
                free = clear[f] >= -margin_m
                if free[0]:
                    i = len(free) - 1 if free.all() else int(np.argmin(free)) - 1
                    angles[j] = cand[f, i]
                else:
                    angles[j] = cand[f, np.argmax(clear[f])]
            else:
                i = int(np.argmax(touching[f]))
                angles[j] = cand[f, i - 1]
        # Bisection between the last free and first touching candidate, all fingers at once.
        lo_b = np.array([angles[j] for j in joints_k])
        hi_b = np.array([cand[f, min(int(np.argmax(touching[f])), FINGER_SEARCH_STEPS - 1)]
                         for f in range(n_fingers)])
        active = np.array([touching[f].any() and not touching[f, 0] for f in range(n_fingers)])
        if active.any():
            for _ in range(FINGER_BISECTION_STEPS):
                mid = 0.5 * (lo_b + hi_b)
                c = clearance(mid[:, None])[:, 0]
                ok = c > margin_m
                lo_b = np.where(active & ok, mid, lo_b)
                hi_b = np.where(active & ~ok, mid, hi_b)
            for f in np.flatnonzero(active):
                angles[joints_k[f]] = lo_b[f]
    return (model.axes * angles[:, None]).reshape(-1)


def grasp_clearance(body: BodyModel, side: str, pose45: np.ndarray, wrist_R, wrist_t,
                    sdf: MeshSDF) -> tuple[float, float]:
    """(penetration >= 0, palm gap >= 0) in metres of a hand pose against the object, as
    metrics.contact.hand_object_distances measures them (all points / palm points)."""
    model = hand_model(body, side)
    angles = _angles_of_pose(model, pose45)
    pts = hand_points_from_angles(model, angles, wrist_R, wrist_t)
    d = sdf(pts)
    return float(max(-d.min(), 0.0)), float(max(d[model.palm].min(), 0.0))


def _angles_of_pose(model: HandModel, pose45: np.ndarray) -> np.ndarray:
    """Signed flexion angles (15,) of a pose made of flexion-axis rotations."""
    aa = np.asarray(pose45, dtype=float).reshape(15, 3)
    return (aa * model.axes).sum(-1)


# --- over time ---------------------------------------------------------------------------------


def blend_hand(pose_from: np.ndarray, pose_to: np.ndarray, num_frames: int) -> np.ndarray:
    """(num_frames, 45) poses easing from pose_from (first frame) to pose_to (last frame) with a
    minimum-jerk profile. Both poses are flexion-axis rotations, so a linear blend of the
    axis-angle vectors is the rotation blend."""
    if num_frames <= 1:
        return np.asarray(pose_to, float)[None].copy()
    w = minimum_jerk(np.linspace(0.0, 1.0, num_frames))[:, None]
    return (1.0 - w) * np.asarray(pose_from, float)[None] + w * np.asarray(pose_to, float)[None]


def finger_track(num_frames: int, rest_pose: np.ndarray, grasp_pose: np.ndarray, grasp_frame: int,
                 release_frame: int | None, blend_frames: int = int(round(FINGER_BLEND_S * FPS))) -> np.ndarray:
    """(num_frames, 45) finger poses of one hand: rest, closing over `blend_frames` to reach the
    grasp pose exactly at `grasp_frame`, held, then opening from `release_frame` back to rest.
    `release_frame=None` keeps the grasp to the end."""
    out = np.repeat(np.asarray(rest_pose, float)[None], num_frames, axis=0)
    g0 = max(0, grasp_frame - blend_frames)
    if grasp_frame >= 0:
        n = grasp_frame - g0 + 1
        out[g0:grasp_frame + 1] = blend_hand(rest_pose, grasp_pose, n)
        end = num_frames if release_frame is None else release_frame + 1
        out[grasp_frame:end] = grasp_pose
    if release_frame is not None:
        r1 = min(num_frames - 1, release_frame + blend_frames)
        out[release_frame:r1 + 1] = blend_hand(grasp_pose, rest_pose, r1 - release_frame + 1)
        out[r1 + 1:] = rest_pose
    return out
