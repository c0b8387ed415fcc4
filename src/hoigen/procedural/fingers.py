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
    Each finger curls with all its joints at once, from slightly open toward the closed reference
    pose, until one of its phalanges comes within `margin_m` of the surface. That phalanx's joint
    and those nearer the palm stop there; the joints beyond it go on curling until another
    phalanx touches (a finger wraps round a pole instead of reaching straight across it and stopping
    there). A finger that touches nothing stays at its rest (relaxed) pose, so a finger beyond the
    object's edge does not make a fist in the air; one already inside when open takes the least
    penetrating curl.
    """
    model = hand_model(body, side)
    sdf = sdf or MeshSDF(mesh, centre=wrist_t, radius_m=HAND_REACH_M)
    n_fingers, K = len(FINGER_NAMES), JOINTS_PER_FINGER
    rest_angles = np.linalg.norm(model.rest_pose.reshape(15, 3), axis=1)
    closed = np.asarray(model.closed_rad, float)
    angles = -np.radians(np.repeat([THUMB_HYPEREXTENSION_DEG if f == "thumb" else FINGER_HYPEREXTENSION_DEG
                                    for f in FINGER_NAMES], K))
    # Each finger's search points and the phalanx (0 .. K-1) each one rides on.
    idx_f = [np.flatnonzero(model.search & (model.point_joint >= 1 + K * f) & (model.point_joint < 1 + K * (f + 1)))
             for f in range(n_fingers)]
    phalanx_f = [model.point_joint[i] - 1 - K * f for f, i in enumerate(idx_f)]
    first = np.zeros(n_fingers, int)  # the first joint of each finger still curling
    done = np.zeros(n_fingers, bool)

    def curled(start: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Angles (5, C, 15): finger f's joints from first[f] on at start + s[f] (closed - start)."""
        a = np.broadcast_to(start, (n_fingers, s.shape[1], 15)).copy()
        for f in range(n_fingers):
            j = np.arange(K * f + first[f], K * (f + 1))
            a[f][:, j] = start[j] + s[f][:, None] * (closed[j] - start[j])
        return a

    def clearance(start: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Min signed distance (5, C, K) of each finger's phalanges at curls s (5, C)."""
        C = s.shape[1]
        G, P = hand_frames(model, curled(start, s), wrist_R, wrist_t)  # (5, C, 16, ...)
        pts = []
        for f in range(n_fingers):
            pj = model.point_joint[idx_f[f]]
            pts.append((P[f][:, pj] + (G[f][:, pj] @ model.points[idx_f[f]][..., None])[..., 0]).reshape(-1, 3))
        d = sdf(np.concatenate(pts))
        out = np.full((n_fingers, C, K), np.inf)
        o = 0
        for f in range(n_fingers):
            df = d[o:o + C * len(idx_f[f])].reshape(C, -1)
            o += C * len(idx_f[f])
            for k in range(K):
                on = phalanx_f[f] == k
                if on.any():
                    out[f, :, k] = df[:, on].min(axis=1)
        return out

    grid = np.linspace(0.0, 1.0, FINGER_SEARCH_STEPS)
    for stage in range(K):
        if done.all():
            break
        start = angles.copy()
        clear = clearance(start, np.broadcast_to(grid, (n_fingers, len(grid))))
        touching = clear.min(axis=2) <= margin_m  # (5, S)
        lo_s, hi_s = np.zeros(n_fingers), np.ones(n_fingers)
        active = np.zeros(n_fingers, bool)
        for f in np.flatnonzero(~done):
            j = np.arange(K * f + first[f], K * (f + 1))
            if not touching[f].any():
                # Nothing to touch: a finger that touched nothing relaxes; the free end of one
                # already stopped on the object stays as it was when its base touched.
                if stage == 0:
                    angles[j] = rest_angles[j]
                done[f] = True
            elif touching[f, 0]:
                if stage == 0:
                    # Inside even when open: the least penetrating curl.
                    angles[j] = curled(start, np.full((n_fingers, 1), grid[np.argmax(clear[f].min(axis=1))]))[f, 0, j]
                done[f] = True
            else:
                i = int(np.argmax(touching[f]))
                lo_s[f], hi_s[f] = grid[i - 1], grid[i]
                active[f] = True
        if not active.any():
            break
        # Bisection between the last free and the first touching curl, all fingers at once.
        for _ in range(FINGER_BISECTION_STEPS):
            mid = 0.5 * (lo_s + hi_s)
            ok = clearance(start, mid[:, None])[:, 0].min(axis=1) > margin_m
            lo_s = np.where(active & ok, mid, lo_s)
            hi_s = np.where(active & ~ok, mid, hi_s)
        at_lo = curled(start, lo_s[:, None])[:, 0]  # (5, 15)
        touched = clearance(start, hi_s[:, None])[:, 0] <= margin_m  # (5, K) phalanges touching
        for f in np.flatnonzero(active):
            j = np.arange(K * f + first[f], K * (f + 1))
            angles[j] = at_lo[f, j]
            # The touching phalanx furthest out stops its joint and those before it.
            first[f] = int(np.flatnonzero(touched[f]).max()) + 1 if touched[f].any() else K
            done[f] = first[f] >= K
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


def fingertip_gaps(body: BodyModel, side: str, pose45: np.ndarray, wrist_R, wrist_t, sdf: MeshSDF) -> np.ndarray:
    """How far (5,) metres, < 0 inside, each fingertip (its last phalanx) of a hand pose is from
    the object, thumb to little finger."""
    model = hand_model(body, side)
    pts = hand_points_from_angles(model, _angles_of_pose(model, pose45), wrist_R, wrist_t)
    d = sdf(pts)
    return np.array([d[model.point_joint == 1 + JOINTS_PER_FINGER * (k + 1) - 1].min()
                     for k in range(len(FINGER_NAMES))])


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
