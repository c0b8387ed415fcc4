"""The kinematic reference a tracker follows, precomputed per frame from a Motion: joint targets,
link and object poses and velocities, the target object, the hand blend alpha, and the
pre-grasp frames the importance-sampled starts are drawn from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hoigen.conventions import (
    ANKLE,
    CONTACT_NAMES,
    FACE_JOINTS,
    GRAVITY,
    HAND_JOINTS,
    LEFT_HAND_JOINTS,
    NUM_JOINTS,
    RIGHT_HAND_JOINTS,
    SIDES,
    WRIST,
)
from hoigen.io.motion import Motion
from hoigen.physics.constants import (
    CONTROL_DT_S,
    FOOT_MOMENT_ARM_M,
    GRIP_CURL,
    GRIP_RAMP_FRAMES,
    HAND_FAR_M,
    HAND_NEAR_M,
    HOLD_DYNAMICS,
    HOLD_FEEDFORWARD,
)
from hoigen.physics.humanoid import ACTUATED_JOINTS, Humanoid, hinge_angles

# The links whose state is observed and rewarded: every joint but the face's.
TRACKED_JOINTS: tuple[int, ...] = tuple(j for j in range(NUM_JOINTS) if j not in FACE_JOINTS)
FINGER_JOINTS: tuple[int, ...] = HAND_JOINTS  # the 30 finger joints of r_hand



def _angular_velocity(R: np.ndarray, dt: float) -> np.ndarray:
    """World angular velocities (T, ..., 3) of rotations R (T, ..., 3, 3) by forward differences
    (the last frame repeats the one before)."""
    rel = R[1:] @ np.swapaxes(R[:-1], -1, -2)
    shape = rel.shape[:-2]
    w = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(*shape, 3) / dt
    return np.concatenate([w, w[-1:]], 0) if len(w) else np.zeros(R.shape[:-1])


def _velocity(x: np.ndarray, dt: float) -> np.ndarray:
    """Forward-difference velocities (T, ...) of x (T, ...); the last frame repeats."""
    v = np.diff(x, axis=0) / dt
    return np.concatenate([v, v[-1:]], 0) if len(v) else np.zeros_like(x)


def _box_distance(points: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Distance (...) of object-frame points (..., 3) to the object's bbox (bottom-centred)."""
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    hi = np.array([size[0] / 2, size[1] / 2, size[2]])
    return np.linalg.norm(points - np.clip(points, lo, hi), axis=-1)


@dataclass(eq=False)
class TrackingReference:
    """Per-frame reference (T frames, L = len(TRACKED_JOINTS) links, K movable objects, H hinges).

    root_pos (T, 3); root_quat (T, 4) wxyz; hinges (T, H) radians; hinge_vel (T, H) rad/s;
    link_pos (T, 55, 3) metres; link_rot (T, 55, 3, 3); link_vel, link_angvel (T, 55, 3);
    obj_pos (K, T, 3); obj_rot (K, T, 3, 3); obj_vel, obj_angvel (K, T, 3);
    target (T,) index of the target object or -1; alpha (T, 2) hand blend (left, right);
    grip (T, H) the PD-target offsets that squeeze a held object (zero but for finger hinges);
    hold_torque (T, H) N m: the hinge torques that hold each pose still (holding_torques);
    pregrasp: per object, the frames before its first grasp (arrays of frame indices).
    """

    root_pos: np.ndarray
    root_quat: np.ndarray
    hinges: np.ndarray
    hinge_vel: np.ndarray
    link_pos: np.ndarray
    link_rot: np.ndarray
    link_vel: np.ndarray
    link_angvel: np.ndarray
    obj_pos: np.ndarray
    obj_rot: np.ndarray
    obj_vel: np.ndarray
    obj_angvel: np.ndarray
    target: np.ndarray
    alpha: np.ndarray
    grip: np.ndarray
    hold_torque: np.ndarray
    pregrasp: list[np.ndarray]
    object_names: list[str]

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])


def pregrasp_frames(motion: Motion, name: str) -> np.ndarray:
    """Frames (n,) of `name`'s interaction segments before either hand's first contact."""
    frames = []
    for seg in motion.segments:
        if seg.get("kind") != "interaction" or seg.get("object") != name:
            continue
        start, end = (int(v) for v in seg["frames"])
        contacts = [ph["contact"][0] for ph in (seg.get("contact_phases") or {}).values()
                    if isinstance(ph, dict) and ph.get("contact")]
        first = min(contacts) if contacts else end
        frames.extend(range(start, max(start + 1, min(first, end))))
    return np.array(sorted(f for f in set(frames) if 0 <= f < motion.num_frames), dtype=np.int64)


def grip_offsets(motion: Motion, hinges: np.ndarray, curl: float = GRIP_CURL,
                 ramp_frames: int = GRIP_RAMP_FRAMES) -> np.ndarray:
    """PD-target offsets (T, H) that make a grasp hold: while a hand's contact label is on, its
    finger hinges aim `curl` times their reference angle further (the grasp's curl from the flat
    rest hand, continued), ramped over `ramp_frames` at each end of the contact."""
    T, H = hinges.shape
    out = np.zeros((T, H))
    if curl == 0 or T == 0:
        return out
    kernel = np.ones(max(1, int(ramp_frames))) / max(1, int(ramp_frames))
    for side, joints in (("left", LEFT_HAND_JOINTS), ("right", RIGHT_HAND_JOINTS)):
        on = np.asarray(motion.contacts[:, CONTACT_NAMES.index(f"{side}_hand")], float) > 0.5
        weight = np.minimum(np.convolve(on, kernel, mode="same"), on)  # 0 outside contact, ramps in and out
        cols = [3 * i + a for i, j in enumerate(ACTUATED_JOINTS) if j in joints for a in range(3)]
        out[:, cols] = curl * weight[:, None] * hinges[:, cols]
    return out


def holding_torques(humanoid: Humanoid, root_pos: np.ndarray, root_quat: np.ndarray, hinges: np.ndarray,
                    contacts: np.ndarray, hand_loads: np.ndarray, dynamics: bool = False) -> np.ndarray:
    """Hinge torques (T, H) that hold each reference pose still against gravity (the static part of
    the inverse dynamics): the feet in contact (CONTACT_NAMES columns of `contacts`; both feet when
    the labels show none) carry the body weight and `hand_loads` (T, 2) kg, the mass each hand
    holds, with the least-norm wrenches that balance the unactuated root; each hinge then needs
    the gravity torque of its joint minus what those wrenches give it. dynamics: also the torques
    that accelerate the body along the reference (inverse dynamics of its finite-difference
    velocities and accelerations, contacts off), not just those that hold it still."""
    import mujoco

    m = humanoid.model
    d = mujoco.MjData(m)
    T, H = hinges.shape
    out = np.zeros((T, H))
    qpos = np.repeat(m.qpos0[None], T, 0)
    qpos[:, 0:3], qpos[:, 3:7] = root_pos, root_quat
    qpos[:, humanoid.hinge_qpos] = hinges
    qvel = np.zeros((T, m.nv))
    qacc = np.zeros((T, m.nv))
    if dynamics and T > 2:
        for t in range(T):
            a, b = max(t - 1, 0), min(t + 1, T - 1)
            mujoco.mj_differentiatePos(m, qvel[t], (b - a) * CONTROL_DT_S, qpos[a], qpos[b])
        qacc = np.gradient(qvel, CONTROL_DT_S, axis=0)
    off = mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    dofs = humanoid.hinge_dof
    ankle = [int(humanoid.joint_body[ANKLE[side]]) for side in SIDES]
    wrist = [int(humanoid.joint_body[WRIST[side]]) for side in SIDES]
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for t in range(T):
        d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_forward(m, d)
        if dynamics:
            flags = m.opt.disableflags
            m.opt.disableflags = flags | off
            mujoco.mj_inverse(m, d)
            m.opt.disableflags = flags
            bias = d.qfrc_inverse.copy()  # M qacc + Coriolis + gravity
        else:
            bias = d.qfrc_bias.copy()  # gravity (at rest)
        for s_, b in enumerate(wrist):  # a held object's weight pulls the hand down
            if hand_loads[t, s_] > 0:
                mujoco.mj_jac(m, d, jacp, None, d.xipos[b], b)
                bias -= jacp.T @ (hand_loads[t, s_] * GRAVITY)
        feet = [s_ for s_ in range(2) if contacts[t, CONTACT_NAMES.index(f"{SIDES[s_]}_foot")] > 0.5] or [0, 1]
        cols = []
        for s_ in feet:  # a force and a moment per foot, at the floor under its ankle
            b = ankle[s_]
            point = np.array([*d.xpos[b][:2], 0.0])
            mujoco.mj_jac(m, d, jacp, jacr, point, b)
            cols += [jacp.T.copy(), FOOT_MOMENT_ARM_M * jacr.T]
        J = np.concatenate(cols, 1)  # (nv, 6 per foot)
        wrench, *_ = np.linalg.lstsq(J[:6], bias[:6], rcond=None)  # the root is held by the feet alone
        out[t] = (bias - J @ wrench)[dofs]
    return out


def build_reference(motion: Motion, body, humanoid: Humanoid) -> TrackingReference:
    """The reference of `motion` for `humanoid` (built from `body`)."""
    from hoigen.body.skeleton import params_to_local_rotmats

    dt = CONTROL_DT_S
    local = params_to_local_rotmats(motion.root_orient.astype(float), motion.pose_body.astype(float),
                                    motion.pose_hand.astype(float))
    joints, global_R = body.fk(motion.trans.astype(float), motion.root_orient.astype(float),
                               motion.pose_body.astype(float), motion.pose_hand.astype(float))
    hinges = np.unwrap(hinge_angles(local), axis=0)
    root_quat = Rotation.from_matrix(global_R[:, 0]).as_quat(scalar_first=True)
    names = [o.name for o in humanoid.objects]
    idx = [motion.object_index(n) for n in names]
    obj_pos = np.asarray(motion.object_trans, float)[idx] if idx else np.zeros((0, motion.num_frames, 3))
    obj_rot = np.asarray(motion.object_rot, float)[idx] if idx else np.zeros((0, motion.num_frames, 3, 3))
    obj_vel = np.stack([_velocity(p, dt) for p in obj_pos]) if idx else np.zeros_like(obj_pos)
    obj_angvel = np.stack([_angular_velocity(R, dt) for R in obj_rot]) if idx else np.zeros_like(obj_pos)

    T = motion.num_frames
    target = np.full(T, -1, dtype=np.int64)
    for seg in motion.segments:  # the object of the current or next interaction
        if seg.get("object") in names:
            a, b = (int(v) for v in seg["frames"])
            target[a:b] = names.index(seg["object"])
    if names:  # frames outside any segment: the nearest object
        free = target < 0
        if free.any():
            d = np.linalg.norm(obj_pos[:, free] - joints[None, free, 0], axis=-1)
            target[free] = d.argmin(0)
    alpha = np.zeros((T, 2))
    for k in range(len(names)):
        on = target == k
        for s, side in enumerate(SIDES):
            wrist = joints[on, WRIST[side]]
            local_pts = np.einsum("tji,tj->ti", obj_rot[k, on], wrist - obj_pos[k, on])
            d = _box_distance(local_pts, humanoid.objects[k].size)
            alpha[on, s] = np.clip((HAND_FAR_M - d) / (HAND_FAR_M - HAND_NEAR_M), 0.0, 1.0)
    loads = np.zeros((T, 2))
    for s_, side in enumerate(SIDES):
        held = (np.asarray(motion.contacts[:, CONTACT_NAMES.index(f"{side}_hand")]) > 0.5) & (target >= 0)
        masses = np.array([o.mass_kg for o in humanoid.objects] or [0.0])
        loads[held, s_] = masses[target[held]]
    both = (loads > 0).sum(1, keepdims=True)
    loads = np.where(loads > 0, loads / np.maximum(both, 1), 0.0)  # two hands share the weight
    hold = (holding_torques(humanoid, np.asarray(motion.trans, float), root_quat, hinges,
                            np.asarray(motion.contacts, float), loads, dynamics=HOLD_DYNAMICS)
            if HOLD_FEEDFORWARD else np.zeros_like(hinges))
    return TrackingReference(
        root_pos=np.asarray(motion.trans, float), root_quat=root_quat, hinges=hinges,
        hinge_vel=_velocity(hinges, dt), link_pos=joints, link_rot=global_R,
        link_vel=_velocity(joints, dt), link_angvel=_angular_velocity(global_R, dt),
        obj_pos=obj_pos, obj_rot=obj_rot, obj_vel=obj_vel, obj_angvel=obj_angvel,
        target=target, alpha=alpha, grip=grip_offsets(motion, hinges), hold_torque=hold, pregrasp=[pregrasp_frames(motion, n) for n in names],
        object_names=names)
