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
from hoigen.geometry.interpolation import slerp_matrices, smoothstep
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
JOIN_BLEND_FRAMES = 30  # a sampled clip's offset from the frame it starts at fades over this many frames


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
PLANT_SPREAD_M = 0.10  # a planted run whose ankle wanders further than this is a slide: made steps
STEP_SWING_FRAMES = 8  # the swing of such a step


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
        out.append(_steps(a[:, :2], clean_labels(on.astype(float), MIN_FOOT_RUN)))
    return np.stack(out, -1)


def _steps(ankle_xy: np.ndarray, on: np.ndarray) -> np.ndarray:
    """`on` (T,) with every run over which the ankle (T, 2) wanders further than PLANT_SPREAD_M
    cut into steps: a piece ends where the ankle has left its first position by that much, a
    swing of STEP_SWING_FRAMES follows, the next piece starts after it. A foot sliding slowly
    (the model's way of stepping back) becomes a foot put down, lifted and put down again."""
    out = np.zeros_like(on)
    for s, e in runs(on):
        a = s
        while a < e:
            d = np.linalg.norm(ankle_xy[a:e] - ankle_xy[a], axis=-1)
            far = np.flatnonzero(d > PLANT_SPREAD_M)
            b = a + int(far[0]) if len(far) else e
            if b - a >= MIN_FOOT_RUN:
                out[a:b] = True
            a = b + STEP_SWING_FRAMES
    return out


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
    t = t + _start_keep(clip.num_frames, sigma)[:, None] * (clip.trans[0] - t[0])
    return dataclasses.replace(clip, trans=t, objects=dict(clip.objects), phases=list(clip.phases))


def _start_keep(T: int, sigma: float) -> np.ndarray:
    """(T,) how much of the offset between a clip's first frame and its smoothed first frame is
    added back: 1 at frame 0, fading by smoothstep to 0 at 3 sigma, so that a smoothed clip
    starts exactly where the clip did and curves into the smoothed motion without a jump."""
    u = np.clip(np.arange(T) / max(3.0 * sigma, 1.0), 0.0, 1.0)
    return 1.0 - smoothstep(u)


def smooth_rotations(clip: Clip, sigma: float = 2.0) -> Clip:
    """`clip` with every body joint's local rotation (root included) low-pass filtered over time
    (Gaussian on unit quaternions kept on one hemisphere, `sigma` frames), easing in from the
    first frame, which stays as it is: sampled windows jitter from frame to frame where the
    corpus does not."""
    T = clip.num_frames
    if T < 3:
        return clip
    aa = np.concatenate([clip.root_orient, clip.pose_body], -1).reshape(T, -1, 3)
    Rs = smooth_matrices(axis_angle_to_matrix(aa), sigma)
    delta = np.einsum("jab,jcb->jac", axis_angle_to_matrix(aa[0]), Rs[0])  # frame 0 times its smoothed self's inverse
    keep = np.broadcast_to(_start_keep(T, sigma)[:, None], Rs.shape[:2])
    Rs = slerp_matrices(np.broadcast_to(np.eye(3), Rs.shape), np.broadcast_to(delta, Rs.shape), keep) @ Rs
    out = np.asarray(matrix_to_axis_angle(Rs)).reshape(T, -1)
    return dataclasses.replace(clip, root_orient=out[:, :3], pose_body=out[:, 3:], objects=dict(clip.objects),
                               phases=list(clip.phases))


CALM_SPEED_MPS = 2.4  # a body joint faster than this (a person's head peaks near 2 m/s in a quick crouch) ...
CALM_SIGMA_FRAMES = 5.0  # ... is smoothed this much more (Gaussian sigma, frames) ...
CALM_REACH_FRAMES = 12  # ... over this many frames either side, easing in and out
CALM_PASSES = 3


def _around(fast: np.ndarray) -> np.ndarray:
    """(T,) blend weight around the frames where `fast` (T,) is on: 1 within CALM_REACH_FRAMES of
    them, easing to 0 over about as many frames beyond."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    m = maximum_filter1d(np.asarray(fast, float), CALM_REACH_FRAMES + 1, mode="constant")
    return np.clip(gaussian_filter1d(m, CALM_REACH_FRAMES / 4.0, mode="constant") * 1.5, 0.0, 1.0)


def _turn_rates(R: np.ndarray) -> np.ndarray:
    """(T-1, ...) rad/s by which rotations R (T, ..., 3, 3) turn from each frame to the next."""
    rel = np.einsum("t...ba,t...bc->t...ac", R[:-1], R[1:])
    return np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)) * FPS


def calm(body, clip: Clip) -> Clip:
    """`clip` with its too-fast stretches slowed: where a body joint moves faster than
    CALM_SPEED_MPS the pelvis path and every body rotation are blended toward a copy smoothed
    with CALM_SIGMA_FRAMES (the blend weight rising to 1 over CALM_REACH_FRAMES around the fast
    frames), again with twice the sigma where that was not enough, up to CALM_PASSES times. A
    sampled window that drops into a crouch in a third of a second does it in two thirds; slow
    motion is left as it is. The first frame never changes."""
    from hoigen.procedural.posture import clip_fk

    T = clip.num_frames
    if T < 2 * CALM_REACH_FRAMES:
        return clip
    sigma = CALM_SIGMA_FRAMES
    for _ in range(CALM_PASSES):
        joints, _ = clip_fk(body, clip)
        v = np.linalg.norm(np.diff(joints[:, :22], axis=0), axis=-1).max(1) * FPS  # (T-1,)
        fast = np.concatenate([[False], v > CALM_SPEED_MPS])
        if not fast.any():
            break
        m = _around(fast)
        m[0] = 0.0
        heavy = smooth_rotations(smooth_path(clip, sigma), sigma)
        clip = _blend(clip, heavy, m)
        sigma *= 2.0
    return clip


OBJECT_CALM_MPS = 1.2  # a carried object faster than this ...
OBJECT_CALM_RAD_S = 2.5  # ... or turning faster than this is smoothed more where it is


def smooth_matrices(R: np.ndarray, sigma: float) -> np.ndarray:
    """Rotations (T, ..., 3, 3) low-pass filtered over time: Gaussian (`sigma` frames) on unit
    quaternions kept on one hemisphere, renormalized."""
    from scipy.ndimage import gaussian_filter1d

    from hoigen.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix

    q = np.asarray(matrix_to_quaternion(np.asarray(R, float)), float)
    for t in range(1, len(q)):
        q[t] *= np.where(np.sum(q[t] * q[t - 1], -1, keepdims=True) < 0.0, -1.0, 1.0)
    q = gaussian_filter1d(q, sigma, axis=0, mode="nearest")
    return np.asarray(quaternion_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True)), float)


def calm_object(t: np.ndarray, R: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """An object path (T, 3), (T, 3, 3) with its too-fast stretches (over OBJECT_CALM_MPS or
    OBJECT_CALM_RAD_S) blended toward a copy smoothed with `sigma`, doubled each pass, up to
    CALM_PASSES times (as `calm` does for the body); the first and last frames kept."""
    from scipy.ndimage import gaussian_filter1d

    T = len(t)
    t, R = np.array(t, float), np.array(R, float)
    if T < 2 * CALM_REACH_FRAMES:
        return t, R
    for _ in range(CALM_PASSES):
        v = np.linalg.norm(np.diff(t, axis=0), axis=-1) * FPS
        w = _turn_rates(R)
        fast = np.concatenate([[False], (v > OBJECT_CALM_MPS) | (w > OBJECT_CALM_RAD_S)])
        if not fast.any():
            break
        m = _around(fast)
        ends = _start_keep(T, sigma)
        m *= (1.0 - ends) * (1.0 - ends[::-1])  # nothing at the first and last frames
        ts = gaussian_filter1d(t, sigma, axis=0, mode="nearest")
        Rs = smooth_matrices(R, sigma)
        t = t + m[:, None] * (ts - t)
        R = slerp_matrices(R, Rs, m)
        sigma *= 2.0
    return t, R


def _blend(a: Clip, b: Clip, w: np.ndarray) -> Clip:
    """Clip a blended toward b frame by frame with weight w (T,): pelvis linearly, every body
    rotation (root included) by slerp; hands, contacts and objects a's."""
    T = a.num_frames
    rot = lambda c: axis_angle_to_matrix(np.concatenate([c.root_orient, c.pose_body], -1).reshape(T, -1, 3))
    Ra, Rb = rot(a), rot(b)
    R = slerp_matrices(Ra, Rb, np.broadcast_to(w[:, None], Ra.shape[:2]))
    aa = np.asarray(matrix_to_axis_angle(R)).reshape(T, -1)
    trans = a.trans + w[:, None] * (b.trans - a.trans)
    return dataclasses.replace(a, trans=trans, root_orient=aa[:, :3], pose_body=aa[:, 3:], objects=dict(a.objects),
                               phases=list(a.phases))


def stand_up(clip: Clip, start: int) -> Clip:
    """`clip` from frame `start` to its end eased back to the posture of its first frame (the
    person as the walk brought them): pelvis height, the root's tilt about its own heading and
    every body joint, weight rising smoothly to 1 at the last frame; the pelvis' floor position
    and heading are the clip's own. After a put-down the models may stay in their crouch, and
    the walk that follows would carry it on."""
    T = clip.num_frames
    if start >= T - 1:
        return clip
    Rr = axis_angle_to_matrix(np.asarray(clip.root_orient, float))
    yaw = np.asarray(heading_yaw_from_root(Rr), float)
    tilt0 = heading_rotation(yaw[0]).T @ Rr[0]
    target = dataclasses.replace(clip, trans=np.array(clip.trans, float),
                                 root_orient=np.asarray(matrix_to_axis_angle(heading_rotation(yaw) @ tilt0)),
                                 pose_body=np.repeat(np.asarray(clip.pose_body[:1], float), T, 0))
    target.trans[:, 2] = clip.trans[0, 2]
    u = np.clip((np.arange(T) - start) / (T - 1 - start), 0.0, 1.0)
    return _blend(clip, target, smoothstep(u))


SPIKE_RAD_S = 12.0  # a joint turning faster than this for a frame or two is a spike (the bound is 15)
SPIKE_REACH = 3  # frames on either side that a spike is bridged over


def despike(clip: Clip, keep: np.ndarray | None = None) -> Clip:
    """`clip` with every short burst of a joint turning faster than SPIKE_RAD_S (root, body and
    finger joints) bridged: its local rotation over the burst and SPIKE_REACH frames on either
    side slerped between the frames just outside. keep (T, 52) bool (root, 21 body joints, 30
    finger joints): entries left as they are
    (a held hand's arm). The first and last frames never change (they join other clips)."""
    T = clip.num_frames
    if T < 2 * SPIKE_REACH + 3:
        return clip
    aa = np.concatenate([clip.root_orient, clip.pose_body, clip.pose_hand], -1).reshape(T, -1, 3)
    R = axis_angle_to_matrix(aa)
    speed = _turn_rates(R)  # (T-1, J)
    out = R.copy()
    changed = False
    for j in range(R.shape[1]):
        fast = np.zeros(T, bool)
        fast[1:] |= speed[:, j] > SPIKE_RAD_S
        for a, b in runs(fast):
            lo, hi = max(a - SPIKE_REACH, 1), min(b + SPIKE_REACH, T - 1)
            if hi - lo > 4 * SPIKE_REACH + 4 or (keep is not None and keep[lo:hi, j].any()):
                continue  # a long fast stretch is motion, not a spike
            u = (np.arange(lo, hi) - (lo - 1)) / (hi - (lo - 1))
            out[lo:hi, j] = slerp_matrices(np.broadcast_to(R[lo - 1, j], (hi - lo, 3, 3)),
                                           np.broadcast_to(R[hi, j], (hi - lo, 3, 3)), u)
            changed = True
    if not changed:
        return clip
    flat = np.asarray(matrix_to_axis_angle(out)).reshape(T, -1)
    return dataclasses.replace(clip, root_orient=flat[:, :3], pose_body=flat[:, 3:66], pose_hand=flat[:, 66:],
                               objects=dict(clip.objects), phases=list(clip.phases))


def join_start(clip: Clip, first: Clip, frames: int = JOIN_BLEND_FRAMES) -> Clip:
    """`clip` joined to `first`'s pose (one frame) without a jump: frame 0 becomes `first`'s
    exactly, and the offset between it and the clip's own start (its frame 1, where the sampled
    motion begins once the hard-masked frame 0 is left) fades out over `frames` frames by
    smoothstep, positions linearly and every joint rotation by slerp (the paper's boundary
    offset Ô_t = O_t + α_t Δ, supplement §B.3). A window whose first frames drift from its first
    pose by dm thus reaches its own motion at about 1.5 dm / `frames` per frame more, never
    more."""
    T = clip.num_frames
    if T < 2:
        return clip
    u = np.clip(np.arange(T) / max(frames, 1), 0.0, 1.0)
    keep = 1.0 - smoothstep(u)  # 1 at frame 0, 0 from `frames` on: how much offset is left
    trans = clip.trans + keep[:, None] * (first.trans[0] - clip.trans[1])
    rot = lambda aa: axis_angle_to_matrix(np.asarray(aa, float).reshape(len(aa), -1, 3))
    R = rot(np.concatenate([clip.root_orient, clip.pose_body], -1))
    R0 = rot(np.concatenate([first.root_orient, first.pose_body], -1))[0]
    delta = np.einsum("jab,jcb->jac", R0, R[1])  # per joint: first's rotation times the clip's own start's inverse
    eye = np.broadcast_to(np.eye(3), R.shape)
    corr = slerp_matrices(eye, np.broadcast_to(delta, R.shape), np.broadcast_to(keep[:, None], R.shape[:2]))
    out = corr @ R
    out[0] = R0
    trans[0] = first.trans[0]
    aa = matrix_to_axis_angle(out).reshape(T, -1)
    return dataclasses.replace(clip, trans=trans, root_orient=aa[:, :3], pose_body=aa[:, 3:],
                               objects=dict(clip.objects), phases=list(clip.phases))
