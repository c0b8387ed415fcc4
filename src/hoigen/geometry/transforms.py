"""Rigid transforms as (R, t) pairs: x_world = R @ x_local + t, for numpy arrays or torch tensors.

R is (..., 3, 3) and t (..., 3); leading dims broadcast. Each function returns the input's kind.
"""

from __future__ import annotations

from hoigen.geometry.rotations import (
    ArrayT,
    _as_arrays,
    _cat,
    _matvec,
    _shape,
    _transpose,
    _xp,
)


def make_transform(rotation: ArrayT, translation: ArrayT) -> ArrayT:
    """Homogeneous matrices (..., 4, 4) [[R, t], [0, 0, 0, 1]] from R (..., 3, 3) and t (..., 3)."""
    r, t = _as_arrays(rotation, translation)
    xp = _xp(r)
    batch = xp.broadcast_shapes(_shape(r)[:-2], _shape(t)[:-1])
    top = _cat(
        [xp.broadcast_to(r, batch + (3, 3)), xp.broadcast_to(t, batch + (3,))[..., None]], -1
    )
    bottom = xp.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return _cat([top, bottom], -2)


def transform_points(rotation: ArrayT, translation: ArrayT, points: ArrayT) -> ArrayT:
    """Points mapped by x -> R @ x + t, in the shape of `points`'s broadcast with the transform.

    rotation (..., 3, 3), translation (..., 3). How `points` is read depends on its rank:
    - points.ndim >= R.ndim: point sets (..., N, 3); every transform applies to all N points of
      its set, batch dims broadcast numpy-style. R (3, 3) with points (T, N, 3) moves all points
      by one transform; R (B, 3, 3) with points (B, N, 3) moves set b by transform b.
    - points.ndim == R.ndim - 1: one point (..., 3) per transform: R (B, 3, 3) with points
      (B, 3) moves point b by transform b; R (3, 3) with points (3,) moves one point.
    To move the same N points by each of B transforms, pass points[None] (1, N, 3).
    """
    r, t, p = _as_arrays(rotation, translation, points)
    if p.ndim >= r.ndim:
        return p @ _transpose(r) + t[..., None, :]
    if p.ndim == r.ndim - 1:
        return _matvec(r, p) + t
    raise ValueError(
        f"transform_points: points of shape {_shape(p)} have fewer dims than one point per "
        f"rotation of shape {_shape(r)}; add the missing batch dims to points."
    )


def invert_transform(rotation: ArrayT, translation: ArrayT) -> tuple[ArrayT, ArrayT]:
    """The inverse (R^T (..., 3, 3), -R^T t (..., 3)) of the transform (R, t)."""
    r, t = _as_arrays(rotation, translation)
    r_inv = _transpose(r)
    return r_inv, -_matvec(r_inv, t)


def compose(
    rotation1: ArrayT, translation1: ArrayT, rotation2: ArrayT, translation2: ArrayT
) -> tuple[ArrayT, ArrayT]:
    """The transform (R1 R2 (..., 3, 3), R1 t2 + t1 (..., 3)) that applies (R2, t2), then (R1, t1).

    In matrices: make_transform(*compose(R1, t1, R2, t2)) == T1 @ T2.
    """
    r1, t1, r2, t2 = _as_arrays(rotation1, translation1, rotation2, translation2)
    return r1 @ r2, _matvec(r1, t2) + t1
