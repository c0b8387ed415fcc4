"""Tracking a run's motion in physics: set up (clip, humanoid, reference), roll a policy or the
PD-only baseline out from the first frame, turn the simulation into tracked.npz (the motion.npz
format) and a report with E_h, E_o, falls and whether each object reached its goal."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from hoigen.conventions import (
    ANKLE,
    CONTACT_NAMES,
    FINGER_CHAINS,
    FOOT,
    HAND_JOINTS,
    NUM_JOINTS,
    WRIST,
)
from hoigen.errors import HoigenError
from hoigen.io.motion import Motion, motion_from_params
from hoigen.physics.constants import FALL_HEIGHT_M, GOAL_TOLERANCE_M
from hoigen.physics.env import TrackingEnv
from hoigen.physics.humanoid import Humanoid, angles_to_local_rotmats, build_humanoid
from hoigen.physics.reference import TRACKED_JOINTS, TrackingReference, build_reference

MIN_CLIP_FRAMES = 2


def parse_frames(text: str | None, num_frames: int) -> tuple[int, int]:
    """'A:B' (either side may be empty) -> (a, b) within the motion; the whole motion for None."""
    if text is None:
        return 0, num_frames
    try:
        a_text, b_text = text.split(":")
        a = int(a_text) if a_text.strip() else 0
        b = int(b_text) if b_text.strip() else num_frames
    except ValueError:
        raise HoigenError(f"--frames {text!r} must look like START:END (frame numbers, e.g. 200:420).") from None
    if not 0 <= a < b <= num_frames or b - a < MIN_CLIP_FRAMES:
        raise HoigenError(f"--frames {text} must satisfy 0 <= START < END <= {num_frames} with at least "
                          f"{MIN_CLIP_FRAMES} frames; the motion has {num_frames} frames.")
    return a, b


def slice_motion(motion: Motion, a: int, b: int) -> Motion:
    """Frames [a, b) of `motion`, with segment and phase frames shifted and clipped to the clip."""
    if (a, b) == (0, motion.num_frames):
        return motion

    def clip(rng):
        lo, hi = max(int(rng[0]), a) - a, min(int(rng[1]), b) - a
        return [lo, hi] if hi > lo else None

    def is_pair(v) -> bool:
        return isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, np.integer)) for x in v)

    def gone(v) -> bool:  # a segment or phase entirely outside the clip
        return isinstance(v, dict) and is_pair(v.get("frames")) and clip(v["frames"]) is None

    def shift(node):
        if isinstance(node, dict):
            out = {}
            for k, v in node.items():
                if is_pair(v):
                    if clip(v) is not None:
                        out[k] = clip(v)
                else:
                    out[k] = shift(v)
            return out
        if isinstance(node, list):
            return [shift(v) for v in node if not gone(v)]
        return node

    segments = shift(copy.deepcopy(motion.segments))
    return Motion(
        fps=motion.fps, trans=motion.trans[a:b], root_orient=motion.root_orient[a:b],
        pose_body=motion.pose_body[a:b], pose_hand=motion.pose_hand[a:b], joints=motion.joints[a:b],
        contacts=motion.contacts[a:b], object_names=list(motion.object_names),
        object_trans=motion.object_trans[:, a:b], object_rot=motion.object_rot[:, a:b], segments=segments,
        meta={**motion.meta, "clip_frames": [a, b]})


@dataclass(eq=False)
class TrackingSetup:
    """What tracking one clip needs: the clip (Motion), body, humanoid, reference, frames (a, b)."""

    motion: Motion
    body: object
    humanoid: Humanoid
    reference: TrackingReference
    frames: tuple[int, int]


def setup(run, frames: str | None = None) -> TrackingSetup:
    """The tracking setup of a loaded run (io.rundir.RunDir), optionally for frames 'A:B'."""
    a, b = parse_frames(frames, run.motion.num_frames)
    clip = slice_motion(run.motion, a, b)
    poses = {n: (clip.object_trans[k, 0], clip.object_rot[k, 0]) for k, n in enumerate(clip.object_names)}
    humanoid = build_humanoid(run.body, run.scene, clip.object_names, poses)
    reference = build_reference(clip, run.body, humanoid)
    return TrackingSetup(clip, run.body, humanoid, reference, (a, b))


@dataclass
class Rollout:
    """One simulated pass over the clip: tracked (Motion), per-frame errors joint_error_m (T,)
    (mean over the tracked joints) and object_error_m (T, K) (movable objects), fell (T,) bool;
    unstable_frame: the frame where the simulation diverged (then held), or None."""

    tracked: Motion
    joint_error_m: np.ndarray
    object_error_m: np.ndarray
    fell: np.ndarray
    unstable_frame: int | None = None
    mean_reward: float = 0.0  # the paper's reward per control step along the rollout


def _contact_labels(humanoid: Humanoid, pairs: list[tuple[int, int]]) -> np.ndarray:
    """(4,) CONTACT_NAMES labels from active geom pairs: a hand touching a movable object, a foot
    touching the floor."""
    m = humanoid.model
    body_of = m.geom_bodyid
    joint_of_body = {int(b): j for j, b in enumerate(humanoid.joint_body)}
    objects = {o.body_id for o in humanoid.objects}
    hands = {side: {WRIST[side], *(j for c in FINGER_CHAINS[side].values() for j in c)} for side in ("left", "right")}
    feet = {side: {ANKLE[side], FOOT[side]} for side in ("left", "right")}
    out = np.zeros(len(CONTACT_NAMES))
    for g1, g2 in pairs:
        for g, other in ((g1, g2), (g2, g1)):
            j = joint_of_body.get(int(body_of[g]))
            if j is None:
                continue
            other_body = int(body_of[other])
            for k, name in enumerate(CONTACT_NAMES):
                side, part = name.split("_")
                if part == "hand" and j in hands[side] and other_body in objects:
                    out[k] = 1
                if part == "foot" and j in feet[side] and other_body == 0:
                    out[k] = 1
    return out


def rollout(s: TrackingSetup, policy: Callable | None = None) -> Rollout:
    """Simulate the clip from its first frame with `policy` (obs -> actions; it moves the CPU
    observations to its own device) or, for None, the PD-only baseline (reference joint angles
    straight to the actuators). No early termination. One environment on the CPU backend (exact
    MuJoCo, and its contacts label tracked.npz) whatever device trained the policy."""
    env = TrackingEnv(s.humanoid, s.reference, 1, device="cpu", terminate=False, auto_reset=False, threads=1)
    env.reset(torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long))
    T = s.reference.num_frames
    h = s.humanoid
    qpos = np.zeros((T, h.model.nq))
    contacts = np.zeros((T, len(CONTACT_NAMES)))
    fell = np.zeros(T, dtype=bool)
    obs = env.get_observations()
    qpos[0] = env.backend.read()["qpos"][0].double().cpu().numpy()
    contacts[0] = _contact_labels(h, env.backend.contacts(0))
    unstable_frame = None
    rewards: list[float] = []
    for t in range(1, T):
        actions = torch.zeros(1, env.num_actions) if policy is None else policy(obs).cpu()
        obs, rew, _, _ = env.step(actions)
        if bool(env.last_terms["unstable"][0]):  # diverged: hold the last good state, count it fallen
            unstable_frame = t
            qpos[t:] = qpos[t - 1]
            fell[t:] = True
            break
        rewards.append(float(rew[0]))
        qpos[t] = env.backend.read()["qpos"][0].double().cpu().numpy()
        contacts[t] = _contact_labels(h, env.backend.contacts(0))
        fell[t] = bool(env.last_terms["fell"][0])
    tracked = motion_from_qpos(s, qpos, contacts)
    tracked_idx = list(TRACKED_JOINTS)
    joint_err = np.linalg.norm(tracked.joints[:, tracked_idx] - s.motion.joints[:, tracked_idx], axis=-1).mean(-1)
    idx = [s.motion.object_index(o.name) for o in h.objects]
    obj_err = (np.linalg.norm(tracked.object_trans[idx] - s.motion.object_trans[idx], axis=-1).T
               if idx else np.zeros((T, 0)))
    return Rollout(tracked, joint_err, obj_err, fell, unstable_frame,
                   float(np.sum(rewards) / max(T - 1, 1)))  # a diverged rollout earns nothing after


def motion_from_qpos(s: TrackingSetup, qpos: np.ndarray, contacts: np.ndarray) -> Motion:
    """A Motion (DESIGN §3) of simulated states qpos (T, nq): SMPL-X parameters from the root and
    hinge angles, joints by FK of the body, movable objects from their free joints (the others
    as in the reference)."""
    h = s.humanoid
    root_R = Rotation.from_quat(qpos[:, 3:7], scalar_first=True)
    local = angles_to_local_rotmats(qpos[:, h.hinge_qpos])
    aa = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(len(qpos), NUM_JOINTS, 3)
    pose_body = aa[:, 1:22].reshape(len(qpos), -1)
    pose_hand = aa[:, list(HAND_JOINTS)].reshape(len(qpos), -1)
    obj_trans = np.asarray(s.motion.object_trans, float).copy()
    obj_rot = np.asarray(s.motion.object_rot, float).copy()
    for o in h.objects:
        k = s.motion.object_index(o.name)
        obj_trans[k] = qpos[:, o.qpos_adr:o.qpos_adr + 3]
        obj_rot[k] = Rotation.from_quat(qpos[:, o.qpos_adr + 3:o.qpos_adr + 7], scalar_first=True).as_matrix()
    meta = {k: v for k, v in s.motion.meta.items() if k in ("body", "scene_path", "clip_frames", "seeds")}
    return motion_from_params(s.body, qpos[:, :3], root_R.as_rotvec(), pose_body, pose_hand, contacts=contacts,
                              object_names=s.motion.object_names, object_trans=obj_trans, object_rot=obj_rot,
                              segments=s.motion.segments, meta=meta)


def falls(fell: np.ndarray) -> int:
    """Number of falls: frames where the pelvis first drops FALL_HEIGHT_M below the reference's."""
    f = np.asarray(fell, dtype=bool)
    return int(np.sum(f[1:] & ~f[:-1]) + (1 if len(f) and f[0] else 0))


def report(s: TrackingSetup, r: Rollout, policy_name: str, extra: dict | None = None) -> dict:
    """The tracking report: E_h / E_o (cm, means over the clip), falls, per-object goal."""
    objects = {}
    for k, o in enumerate(s.humanoid.objects):
        final = float(r.object_error_m[-1, k])
        objects[o.name] = {"final_error_cm": 100 * final, "mean_error_cm": 100 * float(r.object_error_m[:, k].mean()),
                           "goal_reached": bool(final <= GOAL_TOLERANCE_M)}
    return {
        "policy": policy_name,
        "frames": list(s.frames),
        "E_h_cm": 100 * float(r.joint_error_m.mean()),
        "E_o_cm": 100 * float(r.object_error_m.mean()) if r.object_error_m.size else None,
        "falls": falls(r.fell),
        "fallen_frames": int(r.fell.sum()),
        "unstable_frame": r.unstable_frame,
        "objects": objects,
        "goal_tolerance_cm": 100 * GOAL_TOLERANCE_M,
        "fall_height_cm": 100 * FALL_HEIGHT_M,
        **(extra or {}),
    }
