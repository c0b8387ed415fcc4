"""Rigid transforms: known values, broadcasting rules, inverse and composition, numpy/torch."""

import math

import numpy as np
import pytest
import torch

from hoigen.geometry import (
    compose,
    invert_transform,
    make_transform,
    random_rotations,
    rot_z,
    transform_points,
)

TOL = 1e-12
SEED = 0

BACKENDS = {
    "numpy": (lambda a: a, lambda a: a),
    "torch": (lambda a: torch.as_tensor(a), lambda t: t.detach().cpu().numpy()),
}


@pytest.fixture(params=list(BACKENDS), name="backend")
def _backend(request):
    return BACKENDS[request.param]


def homogeneous_apply(r, t, points):
    """Reference: make_transform(r, t) @ [p, 1] for points (..., 3) one per transform."""
    ones = np.ones(points.shape[:-1] + (1,))
    return (make_transform(r, t) @ np.concatenate([points, ones], -1)[..., None])[..., :3, 0]


def test_make_transform_layout_and_broadcasting(backend):
    to, back = backend
    r = rot_z(0.7)
    t = np.arange(15.0).reshape(5, 3)
    m = back(make_transform(to(r), to(t)))
    assert m.shape == (5, 4, 4)
    np.testing.assert_array_equal(m[:, :3, :3], np.broadcast_to(r, (5, 3, 3)))
    np.testing.assert_array_equal(m[:, :3, 3], t)
    np.testing.assert_array_equal(m[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (5, 4)))
    assert make_transform(r, [1.0, 2.0, 3.0]).shape == (4, 4)


def test_transform_points_known_value(backend):
    to, back = backend
    r, t = to(rot_z(math.pi / 2)), to(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(back(transform_points(r, t, to(np.array([1.0, 0.0, 0.0])))),
                               [1.0, 3.0, 3.0], atol=TOL)  # fmt: skip
    points = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    expected = [[1.0, 3.0, 3.0], [0.0, 2.0, 3.0], [1.0, 2.0, 4.0]]
    np.testing.assert_allclose(back(transform_points(r, t, to(points))), expected, atol=TOL)


def test_transform_points_broadcasting_rules(backend):
    to, back = backend
    rng = np.random.default_rng(SEED)
    r = random_rotations(4, seed=SEED)
    t = rng.standard_normal((4, 3))
    sets = rng.standard_normal((4, 6, 3))
    # Point sets: set b moved by transform b.
    out = back(transform_points(to(r), to(t), to(sets)))
    assert out.shape == (4, 6, 3)
    np.testing.assert_allclose(out, homogeneous_apply(r[:, None], t[:, None], sets), atol=TOL)
    # One point per transform.
    out = back(transform_points(to(r), to(t), to(sets[:, 0])))
    assert out.shape == (4, 3)
    np.testing.assert_allclose(out, homogeneous_apply(r, t, sets[:, 0]), atol=TOL)
    # One transform, points with extra batch dims.
    out = back(transform_points(to(r[0]), to(t[0]), to(sets)))
    assert out.shape == (4, 6, 3)
    np.testing.assert_allclose(out, homogeneous_apply(r[0], t[0], sets), atol=TOL)
    # Each of the 4 transforms applied to the same 6 points.
    out = back(transform_points(to(r), to(t), to(sets[:1])))
    assert out.shape == (4, 6, 3)
    np.testing.assert_allclose(out[2], homogeneous_apply(r[2], t[2], sets[0]), atol=TOL)


def test_transform_points_rejects_missing_batch_dims():
    with pytest.raises(ValueError, match="fewer dims"):
        transform_points(np.broadcast_to(np.eye(3), (2, 4, 3, 3)), np.zeros(3), np.zeros(3))


def test_inverse_and_composition_are_identity(backend):
    to, back = backend
    rng = np.random.default_rng(SEED)
    r, t = to(random_rotations(50, seed=SEED)), to(rng.standard_normal((50, 3)))
    points = to(rng.standard_normal((50, 8, 3)))
    r_inv, t_inv = invert_transform(r, t)
    round_trip = transform_points(r_inv, t_inv, transform_points(r, t, points))
    np.testing.assert_allclose(back(round_trip), back(points), atol=TOL)
    for r_id, t_id in (compose(r, t, r_inv, t_inv), compose(r_inv, t_inv, r, t)):
        np.testing.assert_allclose(back(r_id), np.broadcast_to(np.eye(3), (50, 3, 3)), atol=TOL)
        np.testing.assert_allclose(back(t_id), 0.0, atol=TOL)


def test_compose_applies_second_transform_first(backend):
    to, back = backend
    rng = np.random.default_rng(SEED)
    r1, r2 = random_rotations(20, seed=1), random_rotations(20, seed=2)
    t1, t2 = rng.standard_normal((2, 20, 3))
    r, t = compose(to(r1), to(t1), to(r2), to(t2))
    expected = make_transform(r1, t1) @ make_transform(r2, t2)
    np.testing.assert_allclose(back(make_transform(r, t)), expected, atol=TOL)
    p = rng.standard_normal((20, 5, 3))
    expected = transform_points(r1, t1, transform_points(r2, t2, p))
    np.testing.assert_allclose(back(transform_points(r, t, to(p))), expected, atol=TOL)


def test_mixed_kinds_give_torch_and_gradients_flow():
    r = rot_z(0.3)
    t = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64, requires_grad=True)
    out = transform_points(r, t, np.ones((4, 3)))
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float64
    out.sum().backward()
    torch.testing.assert_close(t.grad, torch.full((3,), 4.0, dtype=torch.float64))
    r32 = torch.as_tensor(r, dtype=torch.float32)
    assert transform_points(r32, np.zeros(3), np.ones(3)).dtype == torch.float32
