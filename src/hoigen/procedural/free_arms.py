"""Free hands kept out of the furniture: a hand that holds nothing hangs, swings and relaxes
where the walk, the stand and the release put it, and beside a table or a shelf that can be in
its edge (fingers hanging into a tabletop at the end of a walk, a forearm in a desk while
standing up). Each such stretch is mended after the fact: the hand is moved out the
way that clears it soonest (back, out to the side, up, in toward the body) just far enough,
eased in and out over a few frames, and the arm re-solved to it; the body and its timing stay
as they are.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from hoigen.body.skeleton import BodyModel
from hoigen.clip import Clip
from hoigen.conventions import FINGER_CHAINS, JOINT_INDEX, REFERENCE_HEIGHT_M, SIDES, WRIST, facing_vector
from hoigen.geometry.interpolation import interpolate_rotations
from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root, matrix_to_axis_angle
from hoigen.procedural.clearance import Furniture, body_samples
from hoigen.procedural.posture import clip_fk, ry

# A free forearm or hand deeper than this in furniture is moved out until it is this far clear,
# by the least of these moves that clears it (a hand hanging in a tabletop's edge: 3-7 cm).
FREE_ARM_DEPTH_M = 0.008
FREE_ARM_CLEAR_M = 0.004
FREE_ARM_STEPS_M = np.array([0.015, 0.03, 0.045, 0.06, 0.08, 0.10, 0.12])
# The move eases in and out over about this many frames on either side of where it is needed
# (0.5 s at 30 fps: a hand drawn out of the way, not one that jumps), and fades out over this
# many toward a frame where the hand holds something (its grasp stays exactly where it was
# planned) and from a clip's first frame.
FREE_ARM_EASE_FRAMES = 15
# A mend refused as too quick for the arm (FREE_ARM_MAX_STEP_RAD) is tried again eased over more.
FREE_ARM_EASES_FRAMES = (FREE_ARM_EASE_FRAMES, 2 * FREE_ARM_EASE_FRAMES)
FREE_ARM_HOLD_FADE_FRAMES = 12
# A hand drawn in toward the body keeps its wrist at least this far out to its side of the
# pelvis (a hand beside the thigh; scaled with the body's height).
FREE_ARM_MIN_LATERAL_M = 0.2
FREE_ARM_PASSES = 3  # moved, checked again, up to this often
# Where a clip's arms go in at all is first looked at every few frames (a hand moves at most a
# few millimetres more in between).
FREE_ARM_LOOK_EVERY = 3
FREE_ARM_LOOK_SLACK_M = 0.004
FREE_ARM_LOOK_FRAMES = 12  # frames of a stretch on which its ways out are tried
# The arm's IK starts from the elbow bent this much further where the move is largest (from a
# hanging, nearly straight arm the solver's elbow swivels at random from frame to frame) ...
FREE_ARM_INIT_FLEX_RAD = 0.5
# ... and a mend that turns an arm joint faster than this per frame (9 rad/s, a quick arm move;
# the quality bound is 15), or than the arm turned there before, is not made.
FREE_ARM_MAX_STEP_RAD = 0.3
# The arm's IK is solved on every few frames of a mend; the frames between slerp its rotations.
FREE_ARM_IK_EVERY = 3


def _arm_samples(body: BodyModel, side: str) -> np.ndarray:
    """Mask (S,) of the clearance samples on one side's forearm, hand and fingers (built once,
    kept on the body)."""
    def build() -> np.ndarray:
        js = {JOINT_INDEX[f"{side}_elbow"], WRIST[side], *(j for ch in FINGER_CHAINS[side].values() for j in ch)}
        return np.isin(body_samples(body).joint, sorted(js))

    return body.derived(("free_arm_samples", side), build)


def _between(key_pose: np.ndarray, key: np.ndarray, pose: np.ndarray, joints) -> np.ndarray:
    """pose (n, 63) with the local rotations of `joints` those of key_pose (K, 63) at the frames
    `key` (K,) (increasing, from 0 to n - 1) and slerped between them on the frames between."""
    n = len(pose)
    out = pose.reshape(n, -1, 3).copy()
    sel = [jt - 1 for jt in joints]
    keys = axis_angle_to_matrix(key_pose.reshape(len(key), -1, 3)[:, sel])
    out[:, sel] = matrix_to_axis_angle(interpolate_rotations(key, keys, np.arange(n)))
    return out.reshape(n, -1)


def _ways_out(root_orient: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (9, 3), world, a free hand may be drawn in out of furniture: back, out to
    its side, up, and halfway between each two, then in toward the body, alone and halfway to up
    and to back (never forward or down); and the unit direction (3,) out to the hand's side."""
    yaw = float(heading_yaw_from_root(axis_angle_to_matrix(np.asarray(root_orient, float))))
    fwd = np.append(facing_vector(yaw), 0.0)
    left = np.array([-fwd[1], fwd[0], 0.0])
    out = left if side == "left" else -left
    up = np.array([0.0, 0.0, 1.0])
    ways = np.stack([-fwd, out, up, -fwd + out, -fwd + up, out + up, -out, -out + up, -fwd - out])
    return ways / np.linalg.norm(ways, axis=1, keepdims=True), out


def _depth(spans, frames: np.ndarray, pts: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """How deep (F, ...) spheres at pts (F, ..., 3) of radius rad (...) reach into the furniture
    of their frames (F,) (spans: [first, end) frames and the furniture there)."""
    out = np.full(pts.shape[:-1], -np.inf)
    for a, b, furniture in spans:
        sel = (frames >= a) & (frames < b)
        if sel.any() and furniture:
            out[sel] = furniture.depth(pts[sel], np.broadcast_to(rad, pts[sel].shape[:-1]))
    return out


def keep_free_arms_out(body: BodyModel, clip: Clip, furniture: Furniture | None | list,
                       holding: dict[str, tuple[int, int]] | None = None) -> Clip:
    """`clip` with the forearms and hands of the free hands (outside their [grasp, release)
    frames in `holding`, side -> frames) moved out of `furniture` (or of the furniture of each
    span of frames: a list of (first, end, Furniture)); unchanged where they are out and on the
    first frame (where the clip goes on from the one before)."""
    T = clip.num_frames
    spans = furniture if isinstance(furniture, list) else [(0, T, furniture)]

    def _worst(f: np.ndarray, pose_body: np.ndarray, mask: np.ndarray) -> float:
        """How deep the samples of `mask` go on frames f posed with pose_body (len(f), 63)."""
        joints, G = clip_fk(body, Clip(clip.trans[f], clip.root_orient[f], pose_body, clip.pose_hand[f],
                                       clip.contacts[f]))
        pts = smp.world(np.asarray(joints, float), np.asarray(G, float), mask)
        return float(_depth(spans, f, pts, smp.radius[mask]).max())  # (mask: the side's arm)

    def _posed(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """FK joints and rotations of frames f as the arms are now."""
        joints, G = clip_fk(body, Clip(clip.trans[f], clip.root_orient[f], pb[f], clip.pose_hand[f], clip.contacts[f]))
        return np.asarray(joints, float), np.asarray(G, float)

    if not any(f for _, _, f in spans):
        return clip
    from hoigen.procedural.interaction import _steps, arm_joints, solve_arms

    smp = body_samples(body)
    min_lateral = FREE_ARM_MIN_LATERAL_M * body.height_m / REFERENCE_HEIGHT_M
    idx = np.arange(T)
    pb = clip.pose_body.copy()
    # a first look every few frames for the arms that go in at all (most go nowhere near)
    sub = np.unique(np.append(np.arange(0, T, FREE_ARM_LOOK_EVERY), T - 1))
    joints, G = _posed(sub)
    near = {}
    for sd in SIDES:
        m = _arm_samples(body, sd)
        pts = smp.world(joints, G, m)
        hit = sub[_depth(spans, sub, pts, smp.radius[m]).max(axis=1) > FREE_ARM_DEPTH_M - FREE_ARM_LOOK_SLACK_M]
        if len(hit):  # the frames around those looked at where the arm goes in
            near[sd] = np.unique(np.clip(hit[:, None] + np.arange(-FREE_ARM_LOOK_EVERY, FREE_ARM_LOOK_EVERY + 1),
                                         0, T - 1))
    for side, look_at in near.items():
        mask = _arm_samples(body, side)
        rad = smp.radius[mask]
        # frames from the first and from the nearest held frame (0 inside the hold): the move
        # fades out toward them
        to_hold = idx.astype(float)
        if side in (holding or {}):
            g, r = holding[side]
            to_hold = np.minimum(to_hold, np.where(idx < g, g - idx, np.where(idx >= r, idx - r + 1, 0)))
        fade = np.clip((to_hold - 1.0) / FREE_ARM_HOLD_FADE_FRAMES, 0.0, 1.0)
        look_at = look_at[fade[look_at] > 0.0]  # after the first pass, only where the arm was moved
        wr = WRIST[side]
        arm = arm_joints([side])

        def mend(moves, ease: int, worst: np.ndarray) -> tuple[bool, np.ndarray]:
            """Move the hand by `moves`, each eased in and out over about `ease` frames, where the
            arm's IK allows; (whether any stretch was mended, the frames moved)."""
            delta = np.zeros((T, 3))
            for way, m in moves:
                m = gaussian_filter1d(maximum_filter1d(m, ease), ease / 3.0)
                delta += way[None] * m[:, None]
            delta *= fade[:, None]
            frames = np.flatnonzero(np.linalg.norm(delta, axis=1) > 1e-4)
            if not len(frames):
                return False, frames
            cuts = np.flatnonzero(np.diff(frames) > 1) + 1
            fj, fG = _posed(frames)  # the wrists' targets: where they are, moved by delta
            target = {side: (fj[:, wr] + delta[frames], fG[:, wr])}
            changed = False
            for f in np.split(frames, cuts):  # each stretch solved on its own, frame after frame
                # IK from the elbow bent a little further, as much as the hand moves
                size = np.linalg.norm(delta[f], axis=1)
                flex = FREE_ARM_INIT_FLEX_RAD * size / max(float(size.max()), 1e-9)
                init = pb[f].copy()
                el = JOINT_INDEX[f"{side}_elbow"]
                R_el = axis_angle_to_matrix(init[:, 3 * (el - 1):3 * el])
                init[:, 3 * (el - 1):3 * el] = matrix_to_axis_angle(R_el @ ry(-flex if side == "left" else flex))
                lo, hi = max(int(f[0]) - 1, 0), min(int(f[-1]) + 2, T)
                limit = max(FREE_ARM_MAX_STEP_RAD, _steps(pb[lo:hi], arm).max(initial=0.0))
                # each frame from its own pose, else frame after frame from the one before (an
                # arm that would turn faster than allowed, or go deeper than it was, is left as it
                # was there)
                # (IK on every few frames and the last; the arm slerped between them)
                key = np.unique(np.append(np.arange(0, len(f), FREE_ARM_IK_EVERY), len(f) - 1))
                rows = np.searchsorted(frames, f[key])
                for resolve in (False, True):
                    sol, _ = solve_arms(body, clip.trans[f[key]], clip.root_orient[f[key]], init[key],
                                        clip.pose_hand[f[key]], {sd: (p[rows], R[rows]) for sd, (p, R) in target.items()},
                                        resolve_jumps=resolve)
                    sol = _between(sol, key, init, arm)
                    trial = pb[lo:hi].copy()
                    trial[f - lo] = sol
                    if _steps(trial, arm).max(initial=0.0) <= limit and \
                            _worst(f, sol, mask) <= max(float(worst[f].max()), FREE_ARM_DEPTH_M):
                        pb[f] = sol
                        changed = True
                        break
            return changed, frames

        for _ in range(FREE_ARM_PASSES):
            # (posed on the frames looked at only: row[frame] is a frame's row)
            joints, G = _posed(look_at)
            pts = smp.world(joints, G, mask)
            row = np.full(T, -1)
            row[look_at] = np.arange(len(look_at))
            worst = np.full(T, -np.inf)
            worst[look_at] = _depth(spans, look_at, pts, rad).max(axis=1)
            need = (worst > FREE_ARM_DEPTH_M) & (fade > 0.0)
            if not need.any():
                break
            # per stretch that needs a move, the one way out (back, out to the side, up or
            # between) that clears the hand with the least move; its size per frame the least
            # that clears it there, eased in and out
            runs = np.flatnonzero(np.diff(np.concatenate([[0], need.astype(int), [0]])))
            moves = []  # (way (3,), size per frame (T,)) of each stretch
            for a, b in zip(runs[::2], runs[1::2]):
                ways, out = _ways_out(clip.root_orient[(a + b) // 2], side)
                # (looked at on a few frames of the stretch, the move held between them)
                look = np.unique(np.linspace(a, b - 1, min(b - a, FREE_ARM_LOOK_FRAMES)).round().astype(int))
                K = len(FREE_ARM_STEPS_M)
                first = np.full((len(look), len(ways)), K)  # the first step that clears each frame, each way
                # a hand drawn in toward the body stops short of the hip and thigh
                lateral = (joints[row[look], wr, :2] - clip.trans[look, :2]) @ out[:2] - min_lateral
                for k, step in enumerate(FREE_ARM_STEPS_M):  # (until a way clears every frame)
                    f_, w_ = np.nonzero((first == K) & (lateral[:, None] + step * (ways @ out)[None] >= 0.0))
                    moved = pts[row[look[f_]]] + ways[w_][:, None] * step
                    ok = _depth(spans, look[f_], moved, rad).max(axis=-1) <= -FREE_ARM_CLEAR_M
                    first[f_[ok], w_[ok]] = k
                    if (first < K).all(axis=0).any():
                        break
                w = int(np.argmin(first.max(axis=0) * (K + 1) * len(first) + first.sum(axis=0)))
                if (first[:, w] == K).all():  # no way out this short: left as it is
                    continue
                m = np.zeros(T)
                m[a:b] = FREE_ARM_STEPS_M[np.minimum(first[:, w], K - 1)][np.searchsorted(look, idx[a:b], "right") - 1]
                moves.append((ways[w], m))
            for ease in FREE_ARM_EASES_FRAMES:  # a move refused as too quick is eased in more slowly
                changed, frames = mend(moves, ease, worst)
                if changed or not len(frames):
                    break
            if not changed and len(moves) > 1:
                # Stretches eased into one another are refused together where one of them is too
                # quick: each is tried on its own.
                for move in moves:
                    for ease in FREE_ARM_EASES_FRAMES:
                        done, moved = mend([move], ease, worst)
                        if done:
                            changed, frames = True, np.union1d(frames, moved)
                            break
            if not changed:  # every move was refused: looking again finds the same
                break
            look_at = frames
    return Clip(clip.trans, clip.root_orient, pb, clip.pose_hand, clip.contacts, clip.objects, clip.phases)

