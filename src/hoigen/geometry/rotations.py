"""Rotation conversions (matrix, axis-angle, quaternion, 6D) for numpy arrays and torch tensors.

Every function returns the kind it was given, is batched over leading dims, and is differentiable
in torch (no NaN gradients at the identity). Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import functools
from typing import TypeVar

import numpy as np
import torch

from hoigen.conventions import BODY_TO_WORLD, yaw_of_vector

Array = np.ndarray | torch.Tensor
ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)

# Below this angle the Rodrigues / quaternion coefficients use their Taylor series (error
# O(angle^6) there, far below float64 rounding), which keeps torch gradients finite at zero.
SMALL_ANGLE_RAD = 1e-4
# Floor on the norm when normalizing a vector (as torch.nn.functional.normalize does).
NORMALIZE_EPS = 1e-12
# Shepperd's method divides each candidate by its own |component|; the chosen candidate's is
# >= 1, this floor only keeps the discarded ones finite.
_CANDIDATE_DENOM_FLOOR = 0.1


# --- numpy / torch dispatch (shared with transforms.py and interpolation.py) ------------------


def _is_torch(x: object) -> bool:
    return isinstance(x, torch.Tensor)


def _xp(x: object):
    """The array module (numpy or torch) that `x` belongs to."""
    return torch if _is_torch(x) else np


def _as_arrays(*xs) -> tuple:
    """All of `xs` as one kind of floating array.

    If any is a torch tensor, all become tensors on the first tensor's device with the promoted
    floating dtype of the tensors (torch's default dtype if none is floating); otherwise all
    become numpy arrays with the promoted floating dtype (float64 if none is floating).
    """
    tensors = [x for x in xs if _is_torch(x)]
    if tensors:
        floats = [t.dtype for t in tensors if t.is_floating_point()]
        dtype = (
            functools.reduce(torch.promote_types, floats) if floats else torch.get_default_dtype()
        )
        device = tensors[0].device
        return tuple(torch.as_tensor(x, dtype=dtype, device=device) for x in xs)
    arrays = [np.asarray(x) for x in xs]
    floats = [a.dtype for a in arrays if np.issubdtype(a.dtype, np.floating)]
    dtype = np.result_type(*floats) if floats else np.float64
    return tuple(a.astype(dtype, copy=False) for a in arrays)


def _as_array(x):
    return _as_arrays(x)[0]


def _stack(xs, axis: int):
    return _xp(xs[0]).stack(xs, axis)


def _cat(xs, axis: int):
    return torch.cat(xs, axis) if _is_torch(xs[0]) else np.concatenate(xs, axis)


def _where(cond, a, b):
    """Elementwise `a if cond else b`; one of `a`, `b` may be a Python scalar."""
    if _is_torch(cond):
        like = a if _is_torch(a) else b
        return torch.where(
            cond,
            torch.as_tensor(a, dtype=like.dtype, device=like.device),
            torch.as_tensor(b, dtype=like.dtype, device=like.device),
        )
    return np.where(cond, a, b)


def _sumsq(x, keepdims: bool = False):
    """Sum of squares over the last axis."""
    if _is_torch(x):
        return (x * x).sum(-1, keepdim=keepdims)
    return (x * x).sum(-1, keepdims=keepdims)


def _safe_norm(x):
    """Euclidean norm over the last axis (...,), with a zero (not NaN) torch gradient at 0."""
    sq = _sumsq(x)
    nonzero = sq > 0
    return _where(nonzero, _xp(x).sqrt(_where(nonzero, sq, 1.0)), 0.0)


def _normalize(x):
    """`x` (..., D) scaled to unit length along the last axis."""
    norm = _xp(x).sqrt(_sumsq(x, keepdims=True))
    return x / norm.clip(NORMALIZE_EPS, None)


def _cross(a, b):
    return torch.linalg.cross(a, b, dim=-1) if _is_torch(a) else np.cross(a, b)


def _transpose(m):
    """Swap the last two axes (the matrix transpose of a batch)."""
    return m.swapaxes(-1, -2)


def _matvec(m, v):
    """m (..., 3, 3) applied to v (..., 3) -> (..., 3), batch dims broadcast."""
    return (m @ v[..., None])[..., 0]


def _eye3(like):
    if _is_torch(like):
        return torch.eye(3, dtype=like.dtype, device=like.device)
    return np.eye(3, dtype=like.dtype)


def _shape(x) -> tuple[int, ...]:
    return tuple(x.shape)


# --- helpers ------------------------------------------------------------------------------------


def _skew(v):
    """Cross-product matrices (..., 3, 3) of v (..., 3): _skew(a) @ b == a x b."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = _xp(v).zeros_like(x)
    return _stack(
        [
            _stack([zero, -z, y], -1),
            _stack([z, zero, -x], -1),
            _stack([-y, x, zero], -1),
        ],
        -2,
    )


def _sqrt_positive(x):
    """sqrt(max(x, 0)) with a zero torch gradient where x <= 0."""
    positive = x > 0
    return _where(positive, _xp(x).sqrt(_where(positive, x, 1.0)), 0.0)


def _angle_and_small(axis_angle):
    """(theta2, theta, small) for axis-angle vectors (..., 3); theta is 1 where small."""
    theta2 = _sumsq(axis_angle)
    small = theta2 < SMALL_ANGLE_RAD**2
    theta = _xp(axis_angle).sqrt(_where(small, 1.0, theta2))
    return theta2, theta, small


def _canonical_hemisphere(q):
    """q (..., 4) with the sign chosen so that w >= 0 (q and -q are the same rotation)."""
    return _where(q[..., 0:1] < 0, -q, q)


# --- axis-angle ---------------------------------------------------------------------------------


def axis_angle_to_matrix(axis_angle: ArrayT) -> ArrayT:
    """Rotation matrices (..., 3, 3) from axis-angle vectors (..., 3) (Rodrigues' formula).

    The vector's direction is the axis and its length the angle in radians (right-hand rule).
    """
    aa = _as_array(axis_angle)
    xp = _xp(aa)
    theta2, theta, small = _angle_and_small(aa)
    half = 0.5 * theta
    # R = I + a K + b K^2 with a = sin(t)/t, b = (1 - cos t)/t^2 = 0.5 (sin(t/2) / (t/2))^2;
    # the half-angle form of b avoids the cancellation in 1 - cos t.
    a = _where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, xp.sin(theta) / theta)
    b = _where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, 0.5 * (xp.sin(half) / half) ** 2)
    k = _skew(aa)
    return _eye3(aa) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def matrix_to_axis_angle(matrix: ArrayT) -> ArrayT:
    """Axis-angle vectors (..., 3) of rotation matrices (..., 3, 3), angle in [0, pi].

    Goes through the quaternion, so it is accurate near 0 and near pi. At exactly pi the axis
    sign is arbitrary (both signs are the same rotation).
    """
    return quaternion_to_axis_angle(matrix_to_quaternion(matrix))


# --- quaternions --------------------------------------------------------------------------------


def quaternion_to_matrix(quaternion: ArrayT) -> ArrayT:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) (w, x, y, z); need not be unit."""
    q = _as_array(quaternion)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    two_s = 2.0 / _sumsq(q)
    entries = [
        1.0 - two_s * (y * y + z * z), two_s * (x * y - z * w), two_s * (x * z + y * w),
        two_s * (x * y + z * w), 1.0 - two_s * (x * x + z * z), two_s * (y * z - x * w),
        two_s * (x * z - y * w), two_s * (y * z + x * w), 1.0 - two_s * (x * x + y * y),
    ]  # fmt: skip
    return _stack(entries, -1).reshape(_shape(q)[:-1] + (3, 3))


def matrix_to_quaternion(matrix: ArrayT) -> ArrayT:
    """Unit quaternions (..., 4) (w, x, y, z) of rotation matrices (..., 3, 3), with w >= 0.

    Shepperd's method: of the four closed forms (one per quaternion component) it uses the one
    dividing by the largest component, so it is accurate for every rotation.
    """
    m = _as_array(matrix)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # q_abs[i] = 2 |q_i|.
    q_abs = _sqrt_positive(
        _stack(
            [
                1.0 + m00 + m11 + m22,
                1.0 + m00 - m11 - m22,
                1.0 - m00 + m11 - m22,
                1.0 - m00 - m11 + m22,
            ],
            -1,
        )
    )
    # Row i is 4 q_i q, so row i / (4 |q_i|) is q up to sign.
    by_component = _stack(
        [
            _stack([q_abs[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01], -1),
            _stack([m21 - m12, q_abs[..., 1] ** 2, m10 + m01, m02 + m20], -1),
            _stack([m02 - m20, m10 + m01, q_abs[..., 2] ** 2, m12 + m21], -1),
            _stack([m10 - m01, m20 + m02, m21 + m12, q_abs[..., 3] ** 2], -1),
        ],
        -2,
    )
    candidates = by_component / (2.0 * q_abs[..., None].clip(_CANDIDATE_DENOM_FLOOR, None))
    best = q_abs.argmax(-1)[..., None, None]
    if _is_torch(m):
        q = torch.take_along_dim(candidates, best, dim=-2)[..., 0, :]
    else:
        q = np.take_along_axis(candidates, best, axis=-2)[..., 0, :]
    return _normalize(_canonical_hemisphere(q))


def axis_angle_to_quaternion(axis_angle: ArrayT) -> ArrayT:
    """Unit quaternions (..., 4) (w, x, y, z) of axis-angle vectors (..., 3).

    Not sign-canonicalized: angles above pi give w < 0, so the map stays continuous.
    """
    aa = _as_array(axis_angle)
    xp = _xp(aa)
    theta2, theta, small = _angle_and_small(aa)
    half = 0.5 * theta
    w = _where(small, 1.0 - theta2 / 8.0 + theta2**2 / 384.0, xp.cos(half))
    k = _where(small, 0.5 - theta2 / 48.0 + theta2**2 / 3840.0, xp.sin(half) / theta)
    return _cat([w[..., None], k[..., None] * aa], -1)


def quaternion_to_axis_angle(quaternion: ArrayT) -> ArrayT:
    """Axis-angle vectors (..., 3), angle in [0, pi], of quaternions (..., 4); need not be unit."""
    q = _canonical_hemisphere(_normalize(_as_array(quaternion)))
    xp = _xp(q)
    w, v = q[..., 0], q[..., 1:]
    n2 = _sumsq(v)
    small = n2 < SMALL_ANGLE_RAD**2
    n = xp.sqrt(_where(small, 1.0, n2))
    w_small = _where(small, w, 1.0)  # w ~ 1 where small; 1 elsewhere keeps that branch finite
    # angle = 2 atan2(|v|, w); axis-angle = v * angle / |v|, Taylor-expanded in |v| near 0.
    factor = _where(
        small,
        2.0 / w_small - (2.0 / 3.0) * n2 / w_small**3,
        2.0 * xp.arctan2(n, w) / n,
    )
    return factor[..., None] * v


def quaternion_multiply(q1: ArrayT, q2: ArrayT) -> ArrayT:
    """Hamilton product q1 * q2 (..., 4): the rotation q2 followed by q1."""
    a, b = _as_arrays(q1, q2)
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return _stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


def quaternion_conjugate(quaternion: ArrayT) -> ArrayT:
    """Conjugates (w, -x, -y, -z) (..., 4); the inverse rotation for unit quaternions."""
    q = _as_array(quaternion)
    return _cat([q[..., :1], -q[..., 1:]], -1)


# --- 6D -----------------------------------------------------------------------------------------


def matrix_to_rotation_6d(matrix: ArrayT) -> ArrayT:
    """Continuous 6D representation (..., 6) = concat(R[..., :, 0], R[..., :, 1])."""
    m = _as_array(matrix)
    return _cat([m[..., :, 0], m[..., :, 1]], -1)


def rotation_6d_to_matrix(rotation_6d: ArrayT) -> ArrayT:
    """Rotation matrices (..., 3, 3) from 6D vectors (..., 6) by Gram-Schmidt (Zhou et al. 2019).

    Columns are [b1, b2, b1 x b2] with b1 = a1 / |a1| and b2 the unit part of a2 orthogonal to b1,
    so any 6D vector with independent halves maps to a rotation.
    """
    d6 = _as_array(rotation_6d)
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = _normalize(a1)
    b2 = _normalize(a2 - (b1 * a2).sum(-1)[..., None] * b1)
    b3 = _cross(b1, b2)
    return _stack([b1, b2, b3], -1)


# --- yaw ----------------------------------------------------------------------------------------


def rot_z(yaw_rad) -> Array:
    """Rotations (..., 3, 3) about +z by `yaw_rad` (...) radians, counter-clockwise from above.

    A float or numpy input gives numpy, a tensor gives a tensor.
    """
    yaw = _as_array(yaw_rad)
    xp = _xp(yaw)
    c, s = xp.cos(yaw), xp.sin(yaw)
    zero, one = xp.zeros_like(yaw), xp.ones_like(yaw)
    return _stack(
        [_stack([c, -s, zero], -1), _stack([s, c, zero], -1), _stack([zero, zero, one], -1)], -2
    )


def _yaw_of_xy(direction_xy):
    """Scene yaw (...) of floor directions (..., 2), as conventions.yaw_of_vector."""
    if _is_torch(direction_xy):
        return torch.atan2(-direction_xy[..., 0], direction_xy[..., 1])
    return yaw_of_vector(direction_xy)


def yaw_from_matrix(matrix: ArrayT) -> ArrayT:
    """Scene yaw (...) in (-pi, pi] of the heading R @ [0, 1, 0] (local +y, an object's front).

    The heading is projected on the floor; yaw 0 faces +y, counter-clockwise positive
    (conventions.yaw_of_vector). A vertical heading gives 0.
    """
    m = _as_array(matrix)
    return _yaw_of_xy(m[..., :2, 1])


def heading_yaw_from_root(root_matrix: ArrayT) -> ArrayT:
    """Scene yaw (...) of a body's facing direction root_R @ [0, 0, 1] (SMPL-X forward is +z).

    root_R (..., 3, 3) is the pelvis rotation from the body rest frame to the world, so
    heading_yaw_from_root(rot_z(t) @ BODY_TO_WORLD) == t.
    """
    m = _as_array(root_matrix)
    return _yaw_of_xy(m[..., :2, 2])


def heading_rotation(yaw_rad) -> np.ndarray:
    """Root rotation (..., 3, 3) of an upright body part facing scene yaw `yaw_rad` (...):
    rot_z(yaw) @ BODY_TO_WORLD (numpy); heading_yaw_from_root inverts it."""
    return np.asarray(rot_z(np.asarray(yaw_rad, dtype=float))) @ BODY_TO_WORLD


def wrap_angle(angle):
    """Angles (radians) wrapped to (-pi, pi]: a float for a scalar, else an array."""
    w = np.mod(np.asarray(angle, dtype=float) + np.pi, 2 * np.pi) - np.pi
    w = np.where(w <= -np.pi + 1e-12, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


# --- sampling -----------------------------------------------------------------------------------


def random_rotations(n: int, seed: int | np.random.Generator | None = None) -> np.ndarray:
    """`n` rotation matrices (n, 3, 3), float64, uniform over SO(3).

    Normalized Gaussian 4-vectors are uniform on the unit quaternion sphere, hence on SO(3).
    """
    rng = np.random.default_rng(seed)
    return quaternion_to_matrix(_normalize(rng.standard_normal((n, 4))))


def nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation (..., 3, 3) nearest to each (..., 3, 3) matrix (SVD; a reflection is turned
    into the nearest proper rotation): exact for a rotation, the projection of a predicted or
    averaged one."""
    u, _, vt = np.linalg.svd(np.asarray(matrix, float))
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt
