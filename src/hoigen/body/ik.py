"""Inverse kinematics: batched damped least squares that moves wrists, feet (any joint) to
position and orientation targets while keeping the rest of the pose, and analytic two-bone IK
for fast leg and arm placement (foot locking, reaching).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np
import torch

from hoigen.body.skeleton import BodyModel, forward_kinematics, params_to_local_rotmats
from hoigen.conventions import JOINT_INDEX, NUM_BODY_JOINTS, PARENTS
from hoigen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

# Default IK settings (metres, radians).
IK_MAX_ITERS = 50
IK_TOL_M = 1e-3  # stop a frame once every position target is this close
IK_TOL_RAD = np.radians(1.0)  # ... and every orientation target this close
IK_ROT_WEIGHT_M_PER_RAD = 0.1  # 1 rad of wrist orientation error weighs like 10 cm
IK_POSE_WEIGHT = 1e-6  # pull of each free joint toward its input rotation (m^2 per rad^2)
IK_INITIAL_DAMPING = 1e-3  # Levenberg-Marquardt lambda at the start (m^2)
_DAMPING_DOWN, _DAMPING_UP = 0.3, 4.0
_DAMPING_MIN, _DAMPING_MAX = 1e-7, 1e3

# Joints that a target never drags along by default: the spine, the collars, the root.
_DEFAULT_STOP = frozenset(
    JOINT_INDEX[n] for n in ("pelvis", "spine1", "spine2", "spine3", "left_collar", "right_collar")
)

# Two-bone limbs: (root, mid, end) joints and the rest-frame direction in which the mid joint
# sits off the root-end line when the limb bends (knees forward, elbows back).
LIMBS: dict[str, tuple[int, int, int, tuple[float, float, float]]] = {
    f"{side}_{limb}": (JOINT_INDEX[f"{side}_{a}"], JOINT_INDEX[f"{side}_{b}"],
                       JOINT_INDEX[f"{side}_{c}"], pole)
    for side in ("left", "right")
    for limb, (a, b, c), pole in (
        ("leg", ("hip", "knee", "ankle"), (0.0, 0.0, 1.0)),
        ("arm", ("shoulder", "elbow", "wrist"), (0.0, 0.0, -1.0)),
    )
}  # fmt: skip
_MIN_REACH_M = 1e-6


class IKResult(NamedTuple):
    """IK output (same kind, numpy or torch, as the input pose): trans (..., 3), root_orient
    (..., 3), pose_body (..., 63); position_error_m (..., M) and rotation_error_rad (..., M) per
    target in the order of `targets` (0 where a target has no orientation); iterations."""

    trans: torch.Tensor
    root_orient: torch.Tensor
    pose_body: torch.Tensor
    position_error_m: torch.Tensor
    rotation_error_rad: torch.Tensor
    iterations: int


def _ancestors(j: int) -> list[int]:
    out = []
    while PARENTS[j] >= 0:
        j = PARENTS[j]
        out.append(j)
    return out


def default_free_joints(targets: Iterable[int], with_orientation: Iterable[int] = ()) -> list[int]:
    """Body joints IK may move for `targets`: each target's ancestors up to (not including) the
    spine or collar, plus the target itself when it has an orientation target. A wrist target
    frees shoulder and elbow; an ankle target hip and knee; a foot (toe) target hip, knee, ankle."""
    free: set[int] = set()
    for t in targets:
        for a in _ancestors(t):
            if a in _DEFAULT_STOP:
                break
            free.add(a)
    for t in with_orientation:
        free.add(t)
    return sorted(j for j in free if 1 <= j <= NUM_BODY_JOINTS)


def _log_rot(R: torch.Tensor) -> torch.Tensor:
    return matrix_to_axis_angle(R)


def solve_ik(
    body: BodyModel,
    trans,
    root_orient,
    pose_body,
    pose_hand,
    targets: Mapping[int, object],
    free_joints: Iterable[int] | None = None,
    optimize_trans: bool = False,
    optimize_root: bool = False,
    max_iters: int = IK_MAX_ITERS,
    tol_m: float = IK_TOL_M,
    tol_rad: float = IK_TOL_RAD,
    rot_weight_m_per_rad: float = IK_ROT_WEIGHT_M_PER_RAD,
    pose_weight: float = IK_POSE_WEIGHT,
) -> IKResult:
    """Move joints to targets by Levenberg-Marquardt on the pose, batched over frames.

    trans (..., 3), root_orient (..., 3), pose_body (..., 63), pose_hand (..., 90) or None.
    targets: joint index -> position (..., 3) world, or -> (position, rotation (..., 3, 3) world
    or None); rotations are the joint's global rotation (FK `global_R`). Only `free_joints`
    (body joints 1-21; default `default_free_joints`) change, plus trans / root_orient when
    asked; every other joint keeps its input rotation exactly. Numpy in, numpy out.
    """
    is_np = not isinstance(pose_body, torch.Tensor)
    dtype = torch.float64 if is_np else pose_body.dtype
    device = body.device if is_np else pose_body.device

    def t(x):
        if isinstance(x, torch.Tensor):
            return x.detach().to(device=device, dtype=dtype)
        return torch.as_tensor(np.asarray(x, dtype=float), dtype=dtype, device=device)

    pose_body_t = t(pose_body)
    batch = torch.broadcast_shapes(
        t(trans).shape[:-1], t(root_orient).shape[:-1], pose_body_t.shape[:-1]
    )
    B = int(np.prod(batch)) if batch else 1
    tr0 = t(trans).expand(*batch, 3).reshape(B, 3)
    ro0 = t(root_orient).expand(*batch, 3).reshape(B, 3)
    pb0 = pose_body_t.expand(*batch, 63).reshape(B, 63)
    ph0 = None if pose_hand is None else t(pose_hand).expand(*batch, 90).reshape(B, 90)

    tgt_joints, tgt_pos, tgt_rot = [], [], []
    for j, spec in targets.items():
        pos, rot = spec if isinstance(spec, tuple) else (spec, None)
        tgt_joints.append(int(j))
        tgt_pos.append(t(pos).expand(*batch, 3).reshape(B, 3))
        tgt_rot.append(None if rot is None else t(rot).expand(*batch, 3, 3).reshape(B, 3, 3))
    if not tgt_joints:
        raise ValueError("solve_ik needs at least one target")
    oriented = [j for j, r in zip(tgt_joints, tgt_rot) if r is not None]
    free = sorted(
        set(default_free_joints(tgt_joints, oriented) if free_joints is None else free_joints)
    )
    if any(not 1 <= j <= NUM_BODY_JOINTS for j in free):
        raise ValueError(f"free_joints must be body joints 1-{NUM_BODY_JOINTS}, got {free}")
    rot_joints = ([0] if optimize_root else []) + free  # joints whose local rotation changes
    if not rot_joints and not optimize_trans:
        raise ValueError("solve_ik has nothing to move: give free_joints or optimize_trans/root")
    K, M = len(rot_joints), len(tgt_joints)
    n_dof = 3 * K + (3 if optimize_trans else 0)

    # affects[m, k]: rotating joint k moves target m (k a strict ancestor; or k == m for rotation).
    anc = {m: set(_ancestors(j)) for m, j in enumerate(tgt_joints)}
    affects_pos = torch.tensor([[k in anc[m] for k in rot_joints] for m in range(M)], device=device)
    affects_rot = torch.tensor(
        [[k in anc[m] or k == tgt_joints[m] for k in rot_joints] for m in range(M)], device=device
    )
    rot_rows = [m for m in range(M) if tgt_rot[m] is not None]
    P_tgt = torch.stack(tgt_pos, 1)  # (B, M, 3)
    R_tgt = torch.stack([tgt_rot[m] for m in rot_rows], 1) if rot_rows else None
    w_rot = float(rot_weight_m_per_rad)
    w_pose = float(np.sqrt(pose_weight))
    offsets = body.rest_offsets.to(device=device, dtype=dtype)
    idx_k = torch.tensor(rot_joints, device=device, dtype=torch.long)
    # FK runs over the joints that the targets and the moved joints hang from, only: the same
    # products in the same order as a whole-body FK (the same numbers) for a fraction of the work.
    need = set(tgt_joints) | set(rot_joints)
    for j in list(need):
        need.update(_ancestors(j))
    sub = sorted(need)
    at = {j: i for i, j in enumerate(sub)}
    sub_parents = [-1] + [at[PARENTS[j]] for j in sub[1:]]
    sub_idx = torch.tensor(sub, device=device, dtype=torch.long)
    offsets = offsets[..., sub_idx, :]
    tj = torch.tensor([at[j] for j in tgt_joints], device=device, dtype=torch.long)  # in `sub`

    with torch.no_grad():
        local0 = params_to_local_rotmats(ro0, pb0, ph0)  # (B, 55, 3, 3)
        Rk0 = local0[:, idx_k]
        local0 = local0[:, sub_idx]
        idx_k = torch.tensor([at[k] for k in rot_joints], device=device, dtype=torch.long)  # in `sub`

        def evaluate(Rk: torch.Tensor, tr: torch.Tensor):
            local = local0.clone()
            local[:, idx_k] = Rk
            joints, G = forward_kinematics(local, offsets, tr, parents=sub_parents)
            res = [(joints[:, tj] - P_tgt).reshape(B, 3 * M)]
            rot_err = None
            if rot_rows:
                rot_err = _log_rot(G[:, tj[rot_rows]] @ R_tgt.transpose(-1, -2))  # (B, R, 3)
                res.append(w_rot * rot_err.reshape(B, -1))
            prior = _log_rot(Rk0.transpose(-1, -2) @ Rk).reshape(B, 3 * K)
            res.append(w_pose * prior)
            if optimize_trans:
                res.append(w_pose * (tr - tr0))
            r = torch.cat(res, -1)
            return joints, G, r, (r * r).sum(-1), rot_err

        eye = torch.eye(n_dof, dtype=dtype, device=device)
        d_pos_d_trans = torch.eye(3, dtype=dtype, device=device).repeat(M, 1)  # (3M, 3)

        def jacobian(joints: torch.Tensor, G: torch.Tensor) -> torch.Tensor:
            """(B, rows of the residual, n_dof) for right-multiplied rotation updates."""
            axes = G[:, idx_k].transpose(-1, -2)  # (B, K, 3 axes, 3 xyz): world axes of joint k
            diff = joints[:, tj][:, :, None] - joints[:, idx_k][:, None]  # (B, M, K, 3)
            jp = torch.linalg.cross(
                axes[:, None], diff[:, :, :, None].expand(-1, -1, -1, 3, -1), dim=-1
            )
            jp = jp * affects_pos[None, :, :, None, None]  # (B, M, K, 3 axes, 3 xyz)
            jp = jp.permute(0, 1, 4, 2, 3).reshape(B, 3 * M, 3 * K)
            if optimize_trans:
                jp = torch.cat([jp, d_pos_d_trans.expand(B, -1, -1)], -1)
            rows = [jp]
            if rot_rows:
                jr = axes[:, None] * affects_rot[rot_rows][None, :, :, None, None]
                jr = w_rot * jr.permute(0, 1, 4, 2, 3).reshape(B, 3 * len(rot_rows), 3 * K)
                if optimize_trans:
                    jr = torch.cat([jr, jr.new_zeros(B, 3 * len(rot_rows), 3)], -1)
                rows.append(jr)
            rows.append(w_pose * eye.expand(B, -1, -1))
            return torch.cat(rows, 1)

        Rk, tr = Rk0.clone(), tr0.clone()
        joints, G, r, cost, rot_err = evaluate(Rk, tr)
        lam = torch.full((B,), IK_INITIAL_DAMPING, dtype=dtype, device=device)
        it = 0
        for it in range(1, max_iters + 1):
            done = _converged(joints, tj, P_tgt, rot_err, tol_m, tol_rad)
            if bool(done.all()):
                it -= 1
                break
            J = jacobian(joints, G)
            JtJ = J.transpose(1, 2) @ J
            g = (J.transpose(1, 2) @ r[..., None])[..., 0]
            step = -torch.linalg.solve(JtJ + lam[:, None, None] * eye, g)
            step = step * (~done)[:, None]
            Rk_new = Rk @ axis_angle_to_matrix(step[:, : 3 * K].reshape(B, K, 3))
            tr_new = tr + step[:, 3 * K :] if optimize_trans else tr
            joints_n, G_n, r_n, cost_n, rot_err_n = evaluate(Rk_new, tr_new)
            better = (cost_n < cost) & ~done
            lam = torch.where(
                better, lam * _DAMPING_DOWN, torch.where(done, lam, lam * _DAMPING_UP)
            )
            lam = lam.clamp(_DAMPING_MIN, _DAMPING_MAX)
            b3, b4 = better[:, None, None], better[:, None, None, None]
            Rk = torch.where(b4, Rk_new, Rk)
            tr = torch.where(better[:, None], tr_new, tr)
            joints = torch.where(b3, joints_n, joints)
            G = torch.where(b4, G_n, G)
            r = torch.where(better[:, None], r_n, r)
            cost = torch.where(better, cost_n, cost)
            if rot_err is not None:
                rot_err = torch.where(b3, rot_err_n, rot_err)

        pose_new = pb0.clone().reshape(B, NUM_BODY_JOINTS, 3)
        aa = matrix_to_axis_angle(Rk)
        for k, j in enumerate(rot_joints):
            if j == 0:
                continue
            pose_new[:, j - 1] = aa[:, k]
        root_new = aa[:, 0] if optimize_root else ro0
        pos_err = (joints[:, tj] - P_tgt).norm(dim=-1)
        rot_err_all = torch.zeros(B, M, dtype=dtype, device=device)
        if rot_rows:
            rot_err_all[:, rot_rows] = rot_err.norm(dim=-1)

    out = (
        tr.reshape(*batch, 3),
        root_new.reshape(*batch, 3),
        pose_new.reshape(*batch, 63),
        pos_err.reshape(*batch, M),
        rot_err_all.reshape(*batch, M),
    )
    if is_np:
        out = tuple(x.cpu().numpy() for x in out)
    return IKResult(*out, iterations=it)


def _converged(joints, tj, P_tgt, rot_err, tol_m: float, tol_rad: float) -> torch.Tensor:
    ok = ((joints[:, tj] - P_tgt).norm(dim=-1) < tol_m).all(-1)
    if rot_err is not None:
        ok = ok & (rot_err.norm(dim=-1) < tol_rad).all(-1)
    return ok


# --- analytic two-bone IK -----------------------------------------------------------------------


def _xp_of(x):
    return torch if isinstance(x, torch.Tensor) else np


def _norm(x):
    if isinstance(x, torch.Tensor):
        return torch.linalg.norm(x, dim=-1, keepdim=True)
    return np.linalg.norm(x, axis=-1, keepdims=True)


def _unit(x):
    n = _norm(x)
    return x / (n.clamp_min(1e-12) if isinstance(n, torch.Tensor) else np.maximum(n, 1e-12))


def _dot(a, b):
    return (
        (a * b).sum(-1, keepdims=True)
        if isinstance(a, np.ndarray)
        else (a * b).sum(-1, keepdim=True)
    )


def _orthonormal(v, u):
    """Unit part of v (..., 3) orthogonal to unit u; a fixed perpendicular where v is parallel."""
    xp = _xp_of(u)
    w = v - _dot(v, u) * u
    degenerate = _norm(w) < 1e-9
    if bool(degenerate.any()):
        if xp is torch:
            ex = torch.tensor([1.0, 0.0, 0.0], dtype=u.dtype, device=u.device).expand_as(u)
            ey = torch.tensor([0.0, 1.0, 0.0], dtype=u.dtype, device=u.device).expand_as(u)
            helper = torch.where(u[..., :1].abs() < 0.9, ex, ey)
            w = torch.where(degenerate, helper - _dot(helper, u) * u, w)
        else:
            helper = np.where(np.abs(u[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
            w = np.where(degenerate, helper - _dot(helper, u) * u, w)
    return _unit(w)


def two_bone_ik(root_pos, mid_len, end_len, target, pole):
    """Mid and end joint positions (..., 3) of a two-bone chain reaching for `target`.

    root_pos, target (..., 3) world; mid_len, end_len bone lengths (metres); pole (..., 3) the
    direction (not a point) toward which the mid joint bends, e.g. the knee's forward. The end
    reaches the target exactly when |target - root| is within [|l1 - l2|, l1 + l2]; otherwise
    it stops on the reachable sphere along the root-target line (fully stretched or folded).
    Numpy or torch (the kind of `root_pos`), batched.
    """
    xp = _xp_of(root_pos)
    if xp is torch:
        target = torch.as_tensor(target, dtype=root_pos.dtype, device=root_pos.device)
        pole = torch.as_tensor(pole, dtype=root_pos.dtype, device=root_pos.device)
        root_pos, target, pole = torch.broadcast_tensors(root_pos, target, pole)
    else:
        root_pos, target, pole = np.broadcast_arrays(
            np.asarray(root_pos, float), np.asarray(target, float), np.asarray(pole, float)
        )
    l1, l2 = float(mid_len), float(end_len)
    d = target - root_pos
    dist = _norm(d)
    u = _where_small(dist, _unit(d), _unit(pole))
    reach = xp.clip(dist, max(abs(l1 - l2), _MIN_REACH_M), l1 + l2)
    cos_a = xp.clip((l1 * l1 + reach * reach - l2 * l2) / (2 * l1 * reach), -1.0, 1.0)
    sin_a = xp.sqrt(xp.clip(1.0 - cos_a * cos_a, 0.0, None))
    v = _orthonormal(pole, u)
    mid = root_pos + l1 * (cos_a * u + sin_a * v)
    end = root_pos + reach * u
    return mid, end


def _where_small(dist, a, b):
    small = dist < _MIN_REACH_M
    if isinstance(dist, torch.Tensor):
        return torch.where(small, b, a)
    return np.where(small, b, a)


def _rotation_between(a, b):
    """Minimal rotations (..., 3, 3) taking unit vectors a to b (torch)."""
    axis = torch.linalg.cross(a, b, dim=-1)
    s = axis.norm(dim=-1, keepdim=True)
    c = (a * b).sum(-1, keepdim=True)
    angle = torch.atan2(s, c)
    return axis_angle_to_matrix(axis / s.clamp_min(1e-12) * angle)


def two_bone_rotations(
    parent_R, rest_mid_offset, rest_end_offset, rest_pole, root_pos, mid_pos, end_pos, pole
):
    """Local rotations (..., 3, 3) of the root and mid joints that put the chain at mid_pos,
    end_pos (e.g. from `two_bone_ik`).

    parent_R (..., 3, 3): global rotation of the root joint's parent; rest_mid_offset,
    rest_end_offset (3,): rest offsets of the mid and end joints; rest_pole (3,): rest-frame
    direction of the bend (LIMBS); pole (..., 3): the world bend direction used for mid_pos.
    The bend plane of the rest limb maps onto the target bend plane; the mid joint turns about
    its hinge only. Torch (numpy inputs are converted; outputs follow `parent_R`'s kind).
    """
    is_np = not isinstance(parent_R, torch.Tensor)
    ref = torch.as_tensor(parent_R) if is_np else parent_R
    dtype = ref.dtype if ref.is_floating_point() else torch.float64

    def t(x):
        return torch.as_tensor(
            np.asarray(x) if not isinstance(x, torch.Tensor) else x, dtype=dtype, device=ref.device
        )

    parent_R, root_pos, mid_pos, end_pos, pole = (
        t(x) for x in (parent_R, root_pos, mid_pos, end_pos, pole)
    )
    off_mid, off_end, rest_pole = t(rest_mid_offset), t(rest_end_offset), t(rest_pole)
    a = _unit(off_mid)
    b = _orthonormal(rest_pole, a)
    basis_rest = torch.stack([a, b, torch.linalg.cross(a, b, dim=-1)], -1)  # (3, 3) columns
    a_w = _unit(mid_pos - root_pos)
    u = _unit(end_pos - root_pos)
    v = _orthonormal(pole, u)
    b_w = _orthonormal(v, a_w)
    basis_w = torch.stack([a_w, b_w, torch.linalg.cross(a_w, b_w, dim=-1)], -1)
    G_root = basis_w @ basis_rest.transpose(-1, -2)
    root_local = parent_R.transpose(-1, -2) @ G_root
    e_cur = (G_root @ _unit(off_end)[..., None])[..., 0]
    e_tgt = _unit(end_pos - mid_pos)
    Rw = _rotation_between(e_cur, e_tgt)
    mid_local = G_root.transpose(-1, -2) @ Rw @ G_root
    if is_np:
        return root_local.numpy(), mid_local.numpy()
    return root_local, mid_local


def limb_ik(
    body: BodyModel,
    limb: str,
    trans,
    root_orient,
    pose_body,
    target,
    pole,
    pose_hand=None,
    keep_end_orientation: bool = True,
):
    """pose_body (..., 63) with one limb ("left_leg", "right_leg", "left_arm", "right_arm")
    bent so that its end joint (ankle / wrist) is at `target` (..., 3) world, the mid joint
    (knee / elbow) bending toward world direction `pole` (..., 3). With keep_end_orientation
    the end joint keeps its world orientation (a locked foot stays flat). Numpy in, numpy out.
    """
    root, mid, end, rest_pole = LIMBS[limb]
    is_np = not isinstance(pose_body, torch.Tensor)
    joints, G = body.fk(trans, root_orient, pose_body, pose_hand)
    joints, G = torch.as_tensor(joints), torch.as_tensor(G)
    dtype = joints.dtype
    target = torch.as_tensor(
        np.asarray(target) if not isinstance(target, torch.Tensor) else target, dtype=dtype
    )
    pole = torch.as_tensor(
        np.asarray(pole) if not isinstance(pole, torch.Tensor) else pole, dtype=dtype
    )
    offsets = body.rest_offsets.to(dtype)
    root_pos = joints[..., root, :]
    target, pole = torch.broadcast_tensors(target, pole)
    target = target.expand_as(root_pos)
    pole = pole.expand_as(root_pos)
    mid_pos, end_pos = two_bone_ik(root_pos, offsets[mid].norm(), offsets[end].norm(), target, pole)
    parent_R = G[..., PARENTS[root], :, :]
    R_root, R_mid = two_bone_rotations(
        parent_R, offsets[mid], offsets[end], rest_pole, root_pos, mid_pos, end_pos, pole
    )
    pose = torch.as_tensor(np.asarray(pose_body) if is_np else pose_body, dtype=dtype).clone()
    pose = pose.expand(*root_pos.shape[:-1], 63).clone()
    pose = pose.reshape(*pose.shape[:-1], NUM_BODY_JOINTS, 3)
    pose[..., root - 1, :] = matrix_to_axis_angle(R_root)
    pose[..., mid - 1, :] = matrix_to_axis_angle(R_mid)
    if keep_end_orientation:
        G_mid = parent_R @ R_root @ R_mid
        pose[..., end - 1, :] = matrix_to_axis_angle(G_mid.transpose(-1, -2) @ G[..., end, :, :])
    pose = pose.reshape(*pose.shape[:-2], 63)
    return pose.numpy() if is_np else pose


def swivel_arm(body: BodyModel, trans, root_orient, pose_body, side: str, angle_rad) -> np.ndarray:
    """pose_body (T, 63) with the `side` arm turned by `angle_rad` (T,) about the line from its
    shoulder to its wrist (the elbow swinging round it; positive: right-handed about that line,
    shoulder to wrist), the hand keeping its world pose exactly: the shoulder turns, the elbow
    keeps its bend and the wrist takes the turn back. The null-space motion of an arm whose hand
    is placed (elbow out or in), with no IK."""
    trans, root_orient = np.asarray(trans, float), np.asarray(root_orient, float)
    pose = np.array(pose_body, dtype=float).reshape(len(pose_body), NUM_BODY_JOINTS, 3)
    sh, el, wr = (JOINT_INDEX[f"{side}_{n}"] for n in ("shoulder", "elbow", "wrist"))
    joints, G = body.fk(trans, root_orient, pose.reshape(len(pose), -1), None)
    joints, G = np.asarray(joints, float), np.asarray(G, float)
    axis = joints[:, wr] - joints[:, sh]
    axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), _MIN_REACH_M)
    Q = axis_angle_to_matrix(axis * np.broadcast_to(np.asarray(angle_rad, float), (len(pose),))[:, None])
    G_sh, G_el, G_wr, G_parent = G[:, sh], G[:, el], G[:, wr], G[:, PARENTS[sh]]
    pose[:, sh - 1] = matrix_to_axis_angle(np.einsum("tba,tbc,tcd->tad", G_parent, Q, G_sh))
    pose[:, wr - 1] = matrix_to_axis_angle(np.einsum("tba,tcb,tcd->tad", G_el, Q, G_wr))
    return pose.reshape(len(pose), -1)
