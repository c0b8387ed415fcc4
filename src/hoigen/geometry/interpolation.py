"""Interpolation of positions and rotations over time, and easing curves, for numpy or torch.

Key-framed interpolation is piecewise (linear / slerp) and clamps to the first and last key.
"""

from __future__ import annotations

import numpy as np
import torch

from hoigen.geometry.rotations import (
    ArrayT,
    _as_array,
    _as_arrays,
    _is_torch,
    _normalize,
    _safe_norm,
    _shape,
    _where,
    _xp,
    matrix_to_quaternion,
    quaternion_to_matrix,
)

# Below this angle between two quaternions (radians on the unit 4-sphere) slerp's weights
# sin((1-w)a)/sin(a), sin(wa)/sin(a) are replaced by their limits 1-w, w (relative error a^2/6).
SLERP_SMALL_ANGLE_RAD = 1e-6


def lerp(a: ArrayT, b: ArrayT, w) -> ArrayT:
    """a + w (b - a), elementwise with numpy broadcasting (w is not clamped).

    For vectors a, b (..., D) and per-vector weights w (...), pass w[..., None].
    """
    a, b, w = _as_arrays(a, b, w)
    return a + w * (b - a)


def slerp(q0: ArrayT, q1: ArrayT, w) -> ArrayT:
    """Spherical linear interpolation of quaternions q0, q1 (..., 4) at weights w (...) -> (..., 4).

    Takes the shorter arc (q1 is flipped to q0's hemisphere), returns unit quaternions, and is
    exact and differentiable for identical or nearly identical inputs.
    """
    q0, q1, w = _as_arrays(q0, q1, w)
    xp = _xp(q0)
    q0, q1 = _normalize(q0), _normalize(q1)
    q1 = _where((q0 * q1).sum(-1)[..., None] < 0, -q1, q1)
    # The angle between unit vectors as 2 atan2(|a - b|, |a + b|) is accurate at every angle,
    # unlike acos(a . b) near 0.
    angle = 2.0 * xp.arctan2(_safe_norm(q0 - q1), _safe_norm(q0 + q1))
    small = (angle < SLERP_SMALL_ANGLE_RAD)[..., None]
    angle = _where(small, 1.0, angle[..., None])
    w = w[..., None]
    c0 = _where(small, 1.0 - w, xp.sin((1.0 - w) * angle) / xp.sin(angle))
    c1 = _where(small, w, xp.sin(w * angle) / xp.sin(angle))
    return _normalize(c0 * q0 + c1 * q1)


def slerp_matrices(rotation0: ArrayT, rotation1: ArrayT, w) -> ArrayT:
    """Geodesic interpolation of rotation matrices (..., 3, 3) at weights w (...) -> (..., 3, 3)."""
    r0, r1, w = _as_arrays(rotation0, rotation1, w)
    return quaternion_to_matrix(slerp(matrix_to_quaternion(r0), matrix_to_quaternion(r1), w))


def _segments(key_times, query_times):
    """Per query time (M,): indices of the keys before and after it, and the weight in [0, 1]."""
    key_times, query_times = _as_arrays(key_times, query_times)
    n_keys = _shape(key_times)[0]
    if n_keys == 0:
        raise ValueError("interpolation needs at least one key; key_times is empty.")
    if bool((key_times[1:] <= key_times[:-1]).any()):
        raise ValueError("interpolation key_times must be strictly increasing.")
    if _is_torch(key_times):
        after = torch.searchsorted(key_times.contiguous(), query_times.contiguous(), right=True)
    else:
        after = np.searchsorted(key_times, query_times, side="right")
    if n_keys == 1:
        first = after * 0
        return first, first, _xp(query_times).zeros_like(query_times)
    first = (after - 1).clip(0, n_keys - 2)
    t0, t1 = key_times[first], key_times[first + 1]
    return first, first + 1, ((query_times - t0) / (t1 - t0)).clip(0.0, 1.0)


def _per_key_weight(w, value):
    """Weights (M,) reshaped to (M, 1, ...) to broadcast against per-key values (M, ...)."""
    return w.reshape(_shape(w) + (1,) * (value.ndim - w.ndim))


def interpolate_rotations(key_times, key_rotations: ArrayT, query_times) -> ArrayT:
    """Piecewise-slerp rotations at `query_times` (M,) -> (M, ..., 3, 3).

    key_times (K,) strictly increasing seconds, key_rotations (K, ..., 3, 3). Queries before the
    first key or after the last get that key's rotation.
    """
    key_rotations, key_times, query_times = _as_arrays(key_rotations, key_times, query_times)
    i0, i1, w = _segments(key_times, query_times)
    q = matrix_to_quaternion(key_rotations)
    q0, q1 = q[i0], q[i1]
    return quaternion_to_matrix(slerp(q0, q1, _per_key_weight(w, q0[..., 0])))


def interpolate_positions(key_times, key_values: ArrayT, query_times) -> ArrayT:
    """Piecewise-linear values at `query_times` (M,) -> (M, ...).

    key_times (K,) strictly increasing seconds, key_values (K, ...) (positions (K, ..., 3) or
    any per-key array). Queries outside the keys are clamped to the first / last key.
    """
    key_values, key_times, query_times = _as_arrays(key_values, key_times, query_times)
    i0, i1, w = _segments(key_times, query_times)
    v0, v1 = key_values[i0], key_values[i1]
    return lerp(v0, v1, _per_key_weight(w, v0))


def smoothstep(w: ArrayT) -> ArrayT:
    """3w^2 - 2w^3 of w clamped to [0, 1]: eases 0 -> 1 with zero slope at both ends."""
    w = _as_array(w).clip(0.0, 1.0)
    return w * w * (3.0 - 2.0 * w)


def minimum_jerk(w: ArrayT) -> ArrayT:
    """10w^3 - 15w^4 + 6w^5 of w clamped to [0, 1] (Flash & Hogan 1985).

    The minimum-jerk profile: zero velocity and acceleration at both ends.
    """
    w = _as_array(w).clip(0.0, 1.0)
    return w**3 * (10.0 + w * (-15.0 + 6.0 * w))
