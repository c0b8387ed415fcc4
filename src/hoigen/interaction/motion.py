"""What the learned generator's modules share: a clip as a Sequence the motion models read,
a sampled window back as a clip, contact runs from predicted labels, planted feet, and the
blend that joins a sampled clip to the frame it starts from.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hoigen.clip import Clip
from hoigen.conventions import ANKLE, FPS
from hoigen.data.sequence import Sequence
from hoigen.geometry.interpolation import slerp_matrices
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    heading_yaw_from_root,
    matrix_to_axis_angle,
)

SIDES = ("left", "right")
CONTACT_ON = 0.5
MIN_FOOT_RUN = 3  # frames: a shorter predicted foot contact is a flicker, not a step
FOOT_BLEND_FRAMES = 4  # a planted foot eases into and out of its lock over this many frames
JOIN_BLEND_FRAMES = 8  # a sampled clip eases out of the frame it starts at over this many frames


def clip_sequence(body, clip: Clip, name: str = "clip", obj: tuple | None = None, text: str = "") -> Sequence:
    """`clip` (world) as a Sequence with 55 FK joints; obj: (object_trans (T, 3), object_rot
    (T, 3, 3), mesh) when the window has an object."""
    from hoigen.procedural.posture import clip_fk

    joints, _ = clip_fk(body, clip)
    kw = {}
    if obj is not None:
        kw = {"object_trans": np.asarray(obj[0], float), "object_rot": np.asarray(obj[1], float),
              "object_mesh": obj[2]}
    return Sequence(name=name, trans=np.asarray(clip.trans, float), root_orient=np.asarray(clip.root_orient, float),
                    pose_body=np.asarray(clip.pose_body, float), pose_hand=np.asarray(clip.pose_hand, float),
                    joints=joints, contacts=np.asarray(clip.contacts, float), text=text, **kw)


def sequence_clip(seq: Sequence, pose_hand: np.ndarray) -> Clip:
    """A decoded (world) Sequence as a clip: its body parameters, the given hands (T, 90)."""
    T = seq.num_frames
    return Clip(np.asarray(seq.trans, float).copy(), np.asarray(seq.root_orient, float).copy(),
                np.asarray(seq.pose_body, float).copy(), np.broadcast_to(np.asarray(pose_hand, float), (T, 90)).copy(),
                np.asarray(seq.contacts, float).copy())


def runs(on: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True in a boolean (T,) array."""
    on = np.asarray(on, bool)
    d = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def clean_labels(p: np.ndarray, min_run: int) -> np.ndarray:
    """Labels (T,) bool of predicted probabilities `p` (T,): on above CONTACT_ON, runs and gaps
    shorter than `min_run` frames removed (a gap is filled first, then a short run dropped)."""
    on = np.asarray(p, float) > CONTACT_ON
    for a, b in runs(~on):
        if 0 < a and b < len(on) and b - a < min_run:
            on[a:b] = True
    for a, b in runs(on):
        if b - a < min_run:
            on[a:b] = False
    return on


PLANTED_SPEED_MPS = 0.3  # an ankle moving slower than this (horizontally) may be planted
PLANTED_HEIGHT_M = 0.03  # ... and no higher than this above a flat foot's ankle


def planted(body, clip: Clip, predicted: np.ndarray | None = None) -> np.ndarray:
    """(T, 2) bool: whether each foot (left, right) is planted: its ankle slow and low (and the
    predicted label (T, 2) on, where given), flickers shorter than MIN_FOOT_RUN removed."""
    from hoigen.procedural.posture import clip_fk, leg_geometry

    joints, _ = clip_fk(body, clip)
    flat = leg_geometry(body).flat_ankle_height
    out = []
    for k, side in enumerate(SIDES):
        a = joints[:, ANKLE[side]]
        v = np.linalg.norm(np.gradient(a[:, :2], axis=0), axis=-1) * FPS
        on = (v < PLANTED_SPEED_MPS) & (a[:, 2] < flat + PLANTED_HEIGHT_M)
        if predicted is not None:
            on &= np.asarray(predicted)[:, k] > CONTACT_ON
        out.append(clean_labels(on.astype(float), MIN_FOOT_RUN))
    return np.stack(out, -1)


def plant_feet(body, clip: Clip, feet_on: np.ndarray, keep_first: bool = True) -> Clip:
    """`clip` with each foot held still, flat on the floor, while `feet_on` (T, 2) (left, right)
    says it is planted: the lock is where the ankle is in the middle of the run (where the clip
    starts for a run holding frame 0, so the first frame stays as it is), easing in and out over
    FOOT_BLEND_FRAMES; only the legs change. The clip's foot contacts become `feet_on`."""
    from hoigen.procedural.posture import clip_fk, flat_ankle_position, place_feet

    joints, G = clip_fk(body, clip)
    T = clip.num_frames
    heading = heading_rotation(heading_yaw_from_root(axis_angle_to_matrix(clip.root_orient)))
    targets, rots = {}, {}
    for k, side in enumerate(SIDES):
        a = joints[:, ANKLE[side]].copy()
        R = G[:, ANKLE[side]].copy()
        w = np.zeros(T)
        lock_t, lock_R = a.copy(), R.copy()
        for s, e in runs(feet_on[:, k]):
            m = s if (s == 0 and keep_first) else (s + e - 1) // 2
            if s == 0 and keep_first:
                p, Rl = a[0], R[0]
            else:
                p, Rl = flat_ankle_position(body, a[m, :2]), heading[m]
            lock_t[s:e], lock_R[s:e], w[s:e] = p, Rl, 1.0
            for i in range(1, FOOT_BLEND_FRAMES + 1):
                f = 1.0 - i / (FOOT_BLEND_FRAMES + 1)
                for j in (s - i, e - 1 + i):
                    if 0 <= j < T and f > w[j]:
                        lock_t[j], lock_R[j], w[j] = p, Rl, f
        if keep_first:
            w[0] = 0.0
        targets[side] = a + w[:, None] * (lock_t - a)
        rots[side] = slerp_matrices(R, lock_R, w)
    # No foot below the floor: an ankle whose foot would reach under it is raised by as much.
    from hoigen.procedural.posture import foot_world_points

    J = np.array(joints)
    Gr = np.array(G)
    from hoigen.conventions import FOOT

    for side in SIDES:
        J[:, ANKLE[side]] = targets[side]
        Gr[:, ANKLE[side]] = rots[side]
        Gr[:, FOOT[side]] = rots[side]  # place_feet leaves the toes unbent
    low = foot_world_points(body, _with_toes(J, Gr, body), Gr)[..., 2]  # (T, 6): left heel, ball, toe, right ...
    for k, side in enumerate(SIDES):
        targets[side][:, 2] += np.maximum(-low[:, 3 * k:3 * k + 3].min(1), 0.0)
    out = place_feet(body, clip, targets["left"], targets["right"], rots["left"], rots["right"])
    contacts = np.array(out.contacts, float)
    contacts[:, 2:4] = feet_on
    return dataclasses.replace(out, contacts=contacts)


def _with_toes(joints: np.ndarray, G: np.ndarray, body) -> np.ndarray:
    """joints with each toe-ball joint moved rigidly with its ankle (rotation G[ankle]), as it
    is once the ankle is placed there with the toes unbent."""
    from hoigen.conventions import FOOT

    out = np.array(joints)
    off = np.asarray(body.rest_offsets, float)
    for side in SIDES:
        out[:, FOOT[side]] = out[:, ANKLE[side]] + np.einsum("tij,j->ti", G[:, ANKLE[side]], off[FOOT[side]])
    return out


def smooth_path(clip: Clip, sigma: float = 1.5) -> Clip:
    """`clip` with the pelvis path low-pass filtered (Gaussian, `sigma` frames; the first frame
    kept): a sampled window meets its hard-masked waypoints exactly, and where the frames around
    one disagree with it the pelvis jumps there; this takes the jump out."""
    from scipy.ndimage import gaussian_filter1d

    if clip.num_frames < 3:
        return clip
    t = gaussian_filter1d(np.asarray(clip.trans, float), sigma, axis=0, mode="nearest")
    w = np.clip(np.arange(clip.num_frames) / 4.0, 0.0, 1.0)[:, None]
    t = clip.trans + w * (t - clip.trans)
    return dataclasses.replace(clip, trans=t, objects=dict(clip.objects), phases=list(clip.phases))


def join_start(clip: Clip, first: Clip, frames: int = JOIN_BLEND_FRAMES) -> Clip:
    """`clip` eased out of `first`'s pose (one frame): frame 0 is `first`'s exactly and frame i
    < `frames` is interpolated from it toward the clip's own frame i by smoothstep(i / frames)
    (positions linearly, every joint rotation by slerp), so that a sampled window whose first
    frames drift from its hard-masked first pose starts where the motion is without a jump."""
    T = clip.num_frames
    u = np.clip(np.arange(T) / max(frames, 1), 0.0, 1.0)
    w = u * u * (3 - 2 * u)  # 0 at frame 0, 1 from `frames` on
    trans = first.trans[0] + w[:, None] * (clip.trans - first.trans[0])
    rot = lambda aa: axis_angle_to_matrix(np.asarray(aa, float).reshape(len(aa), -1, 3))
    R = rot(np.concatenate([clip.root_orient, clip.pose_body], -1))
    R0 = np.broadcast_to(rot(np.concatenate([first.root_orient, first.pose_body], -1))[0], R.shape)
    aa = matrix_to_axis_angle(slerp_matrices(R0, R, np.broadcast_to(w[:, None], R.shape[:2]))).reshape(T, -1)
    return dataclasses.replace(clip, trans=trans, root_orient=aa[:, :3], pose_body=aa[:, 3:],
                               objects=dict(clip.objects), phases=list(clip.phases))
