"""Interpolation: slerp geodesics, key-framed rotations and positions, easing curves."""

import math

import numpy as np
import pytest
import torch

from hoigen.geometry import (
    interpolate_positions,
    interpolate_rotations,
    lerp,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    minimum_jerk,
    quaternion_to_matrix,
    random_rotations,
    rot_z,
    slerp,
    slerp_matrices,
    smoothstep,
)

TOL = 1e-9
SEED = 0

BACKENDS = {
    "numpy": (lambda a: a, lambda a: a),
    "torch": (lambda a: torch.as_tensor(a), lambda t: t.detach().cpu().numpy()),
}


@pytest.fixture(params=list(BACKENDS), name="backend")
def _backend(request):
    return BACKENDS[request.param]


def relative_angle(r0, r1):
    """Geodesic angle (...) between rotation matrices (..., 3, 3)."""
    return np.linalg.norm(matrix_to_axis_angle(r0.swapaxes(-1, -2) @ r1), axis=-1)


def test_lerp(backend):
    to, back = backend
    a, b = to(np.array([0.0, 2.0])), to(np.array([4.0, -2.0]))
    np.testing.assert_allclose(back(lerp(a, b, 0.25)), [1.0, 1.0])
    np.testing.assert_allclose(back(lerp(a, b, to(np.array([0.0, 1.0])))), [0.0, -2.0])


def test_slerp_midpoint_of_identity_and_rot_z(backend):
    to, back = backend
    q0 = matrix_to_quaternion(to(np.eye(3)))
    q1 = matrix_to_quaternion(to(rot_z(1.0)))
    np.testing.assert_allclose(back(quaternion_to_matrix(slerp(q0, q1, 0.5))), rot_z(0.5),
                               atol=TOL)  # fmt: skip
    # Constant angular speed along the arc, and endpoints reproduced.
    w = np.linspace(0.0, 1.0, 11)
    out = back(quaternion_to_matrix(slerp(q0, q1, to(w))))
    np.testing.assert_allclose(out, rot_z(w), atol=TOL)


def test_slerp_takes_the_short_way(backend):
    to, back = backend
    q0 = matrix_to_quaternion(to(np.eye(3)))
    q1 = matrix_to_quaternion(to(rot_z(4.0)))  # = rot_z(4 - 2 pi): the short way is clockwise
    mid = back(quaternion_to_matrix(slerp(q0, q1, 0.5)))
    np.testing.assert_allclose(mid, rot_z((4.0 - 2.0 * math.pi) / 2.0), atol=TOL)
    # Either sign of q1 is the same rotation and gives the same path.
    flipped = back(quaternion_to_matrix(slerp(q0, -q1, 0.5)))
    np.testing.assert_allclose(flipped, mid, atol=TOL)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-6, 1e-4])
def test_slerp_near_identical_quaternions(angle, backend):
    to, back = backend
    q0 = matrix_to_quaternion(to(rot_z(0.3)))
    q1 = matrix_to_quaternion(to(rot_z(0.3 + angle)))
    out = back(quaternion_to_matrix(slerp(q0, q1, to(np.array([0.0, 0.3, 1.0])))))
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, rot_z(0.3 + angle * np.array([0.0, 0.3, 1.0])), atol=1e-14)


def test_slerp_gradient_finite_for_identical_inputs():
    q0 = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64, requires_grad=True)
    q1 = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64, requires_grad=True)
    w = torch.tensor(0.25, dtype=torch.float64, requires_grad=True)
    slerp(q0, q1, w)[1:].sum().backward()
    for g in (q0.grad, q1.grad, w.grad):
        assert torch.isfinite(g).all()
    # Near q0 = q1, slerp is linear: d out_x / d q1_x = w.
    torch.testing.assert_close(q1.grad[1], torch.tensor(0.25, dtype=torch.float64))


def test_slerp_matrices_is_the_geodesic(backend):
    to, back = backend
    r0, r1 = random_rotations(200, seed=1), random_rotations(200, seed=2)
    w = np.random.default_rng(SEED).uniform(size=200)
    out = back(slerp_matrices(to(r0), to(r1), to(w)))
    total = relative_angle(r0, r1)
    np.testing.assert_allclose(relative_angle(r0, out), w * total, atol=1e-7)
    np.testing.assert_allclose(relative_angle(out, r1), (1.0 - w) * total, atol=1e-7)
    np.testing.assert_allclose(back(slerp_matrices(to(np.eye(3)), to(rot_z(2.0)), 0.25)),
                               rot_z(0.5), atol=TOL)  # fmt: skip


def test_interpolate_rotations_keys_midpoints_and_clamping(backend):
    to, back = backend
    key_times = np.array([0.0, 1.0, 3.0])
    key_yaw = np.array([0.0, 1.0, -0.5])
    key_r = rot_z(key_yaw)
    out = back(interpolate_rotations(to(key_times), to(key_r), to(key_times)))
    np.testing.assert_allclose(out, key_r, atol=TOL)
    query = np.array([-1.0, 0.5, 2.0, 2.5, 3.0, 9.0])
    out = back(interpolate_rotations(to(key_times), to(key_r), to(query)))
    assert out.shape == (6, 3, 3)
    np.testing.assert_allclose(out, rot_z(np.interp(query, key_times, key_yaw)), atol=TOL)


def test_interpolate_rotations_batched_keys(backend):
    to, back = backend
    key_times = np.array([0.0, 2.0])
    key_r = random_rotations(2 * 5, seed=SEED).reshape(2, 5, 3, 3)
    query = np.array([0.0, 0.5, 2.0])
    out = back(interpolate_rotations(to(key_times), to(key_r), to(query)))
    assert out.shape == (3, 5, 3, 3)
    np.testing.assert_allclose(out[0], key_r[0], atol=TOL)
    np.testing.assert_allclose(out[2], key_r[1], atol=TOL)
    np.testing.assert_allclose(out[1], slerp_matrices(key_r[0], key_r[1], 0.25), atol=TOL)


def test_interpolate_positions_is_piecewise_linear_and_clamped(backend):
    to, back = backend
    key_times = np.array([0.0, 1.0, 3.0])
    key_x = np.random.default_rng(SEED).standard_normal((3, 4, 3))
    query = np.linspace(-1.0, 4.0, 21)
    out = back(interpolate_positions(to(key_times), to(key_x), to(query)))
    assert out.shape == (21, 4, 3)
    expected = np.apply_along_axis(lambda per_key: np.interp(query, key_times, per_key), 0, key_x)
    np.testing.assert_allclose(out, expected, atol=TOL)


def test_single_key_and_bad_key_times():
    r = rot_z(np.array([0.4]))
    out = interpolate_rotations(np.array([1.0]), r, np.array([0.0, 1.0, 5.0]))
    np.testing.assert_allclose(out, np.broadcast_to(r, (3, 3, 3)), atol=TOL)
    x = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(interpolate_positions([2.0], x, [0.0, 3.0]), np.repeat(x, 2, 0))
    with pytest.raises(ValueError, match="strictly increasing"):
        interpolate_positions(np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), np.array([0.5]))


def test_easing_curves_known_values(backend):
    to, back = backend
    w = to(np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0]))
    np.testing.assert_allclose(back(smoothstep(w)), [0.0, 0.0, 0.15625, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(back(minimum_jerk(w)), [0.0, 0.0, 0.103515625, 0.5, 1.0, 1.0])


@pytest.mark.parametrize("curve", [smoothstep, minimum_jerk])
def test_easing_curves_start_and_end_at_rest(curve):
    w = torch.tensor([0.0, 1.0], dtype=torch.float64, requires_grad=True)
    (velocity,) = torch.autograd.grad(curve(w).sum(), w, create_graph=True)
    torch.testing.assert_close(velocity, torch.zeros(2, dtype=torch.float64))
    inside = torch.linspace(0.01, 0.99, 50, dtype=torch.float64, requires_grad=True)
    (velocity,) = torch.autograd.grad(curve(inside).sum(), inside)
    assert (velocity > 0).all()  # monotone


def test_interpolation_on_float32_tensors_with_numpy_times():
    key_r = torch.as_tensor(rot_z(np.array([0.0, 1.0])), dtype=torch.float32)
    out = interpolate_rotations(np.array([0.0, 1.0]), key_r, np.array([0.5]))
    assert out.dtype == torch.float32
    torch.testing.assert_close(out[0], torch.as_tensor(rot_z(0.5), dtype=torch.float32))
