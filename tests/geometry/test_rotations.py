"""Rotation conversions: round trips, known values, edge angles, numpy/torch agreement, grads."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from hoigen.conventions import BODY_TO_WORLD, facing_vector
from hoigen.geometry import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    matrix_to_rotation_6d,
    quaternion_conjugate,
    quaternion_multiply,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
    random_rotations,
    rot_z,
    rotation_6d_to_matrix,
    yaw_from_matrix,
)

TOL = 1e-6
N_RANDOM = 1000
SEED = 0

# Each backend: (convert a numpy array to it, convert back to numpy).
BACKENDS = {
    "numpy": (lambda a: a, lambda a: a),
    "torch": (lambda a: torch.as_tensor(a), lambda t: t.detach().cpu().numpy()),
}


@pytest.fixture(params=list(BACKENDS), name="backend")
def _backend(request):
    return BACKENDS[request.param]


def random_axes(n, rng):
    axes = rng.standard_normal((n, 3))
    return axes / np.linalg.norm(axes, axis=-1, keepdims=True)


def rot_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def assert_rotations(r):
    eye = np.broadcast_to(np.eye(3), r.shape)
    np.testing.assert_allclose(r @ r.swapaxes(-1, -2), eye, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)


# --- sampling -----------------------------------------------------------------------------------


def test_random_rotations_are_uniform_rotations_and_reproducible():
    r = random_rotations(N_RANDOM, seed=SEED)
    assert isinstance(r, np.ndarray) and r.shape == (N_RANDOM, 3, 3) and r.dtype == np.float64
    assert_rotations(r)
    np.testing.assert_array_equal(r, random_rotations(N_RANDOM, seed=SEED))
    assert not np.allclose(r, random_rotations(N_RANDOM, seed=SEED + 1))
    # Haar measure: every entry has mean 0 and variance 1/3 (std of the mean ~0.018 here).
    np.testing.assert_allclose(r.mean(axis=0), 0.0, atol=0.1)
    np.testing.assert_allclose((r**2).mean(axis=0), 1.0 / 3.0, atol=0.05)


# --- round trips --------------------------------------------------------------------------------


def test_round_trips_over_random_rotations(backend):
    to, back = backend
    r_np = random_rotations(N_RANDOM, seed=SEED)
    r = to(r_np)
    np.testing.assert_allclose(back(axis_angle_to_matrix(matrix_to_axis_angle(r))), r_np, atol=TOL)
    np.testing.assert_allclose(back(quaternion_to_matrix(matrix_to_quaternion(r))), r_np, atol=TOL)
    np.testing.assert_allclose(
        back(rotation_6d_to_matrix(matrix_to_rotation_6d(r))), r_np, atol=TOL
    )
    aa = matrix_to_axis_angle(r)
    q = matrix_to_quaternion(r)
    np.testing.assert_allclose(back(quaternion_to_axis_angle(axis_angle_to_quaternion(aa))),
                               back(aa), atol=TOL)  # fmt: skip
    np.testing.assert_allclose(back(matrix_to_axis_angle(axis_angle_to_matrix(aa))), back(aa),
                               atol=TOL)  # fmt: skip
    np.testing.assert_allclose(back(axis_angle_to_quaternion(quaternion_to_axis_angle(q))),
                               back(q), atol=TOL)  # fmt: skip
    np.testing.assert_allclose(back(matrix_to_quaternion(quaternion_to_matrix(q))), back(q),
                               atol=TOL)  # fmt: skip


def test_matrix_to_quaternion_is_unit_canonical_and_matches_axis_angle(backend):
    to, back = backend
    r = to(random_rotations(N_RANDOM, seed=SEED))
    q = back(matrix_to_quaternion(r))
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(q, back(axis_angle_to_quaternion(matrix_to_axis_angle(r))),
                               atol=TOL)  # fmt: skip


def test_matrix_to_axis_angle_angle_is_in_zero_to_pi():
    aa = matrix_to_axis_angle(random_rotations(N_RANDOM, seed=SEED))
    angle = np.linalg.norm(aa, axis=-1)
    assert (angle >= 0).all() and (angle <= math.pi + 1e-12).all()


@pytest.mark.parametrize(
    ("quaternion", "matrix"),
    [
        ([0.0, 1.0, 0.0, 0.0], np.diag([1.0, -1.0, -1.0])),  # pi about x: x branch
        ([0.0, 0.0, 1.0, 0.0], np.diag([-1.0, 1.0, -1.0])),  # pi about y: y branch
        ([0.0, 0.0, 0.0, 1.0], np.diag([-1.0, -1.0, 1.0])),  # pi about z: z branch
        ([1.0, 0.0, 0.0, 0.0], np.eye(3)),  # identity: trace branch
    ],
)
def test_matrix_to_quaternion_each_branch(quaternion, matrix, backend):
    to, back = backend
    np.testing.assert_allclose(back(matrix_to_quaternion(to(matrix))), quaternion, atol=1e-15)
    np.testing.assert_allclose(back(quaternion_to_matrix(to(np.array(quaternion)))), matrix,
                               atol=1e-15)  # fmt: skip


# --- edge angles ------------------------------------------------------------------------------


@pytest.mark.parametrize("gap", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_axis_angle_near_pi(gap, backend):
    to, back = backend
    axes = random_axes(64, np.random.default_rng(SEED))
    aa = axes * (math.pi - gap)
    r = axis_angle_to_matrix(to(aa))
    aa_back = back(matrix_to_axis_angle(r))
    np.testing.assert_allclose(np.linalg.norm(aa_back, axis=-1), math.pi - gap, atol=TOL)
    np.testing.assert_allclose(back(axis_angle_to_matrix(to(aa_back))), back(r), atol=TOL)
    if gap > 0:  # below pi the axis-angle vector is unique
        np.testing.assert_allclose(aa_back, aa, atol=TOL)
    else:  # at pi either sign of the axis is the same rotation
        err_same = np.linalg.norm(aa_back - aa, axis=-1)
        err_flipped = np.linalg.norm(aa_back + aa, axis=-1)
        assert np.minimum(err_same, err_flipped).max() < TOL


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1.01e-4, 1e-3])
def test_axis_angle_near_zero(angle, backend):
    to, back = backend
    axes = random_axes(64, np.random.default_rng(SEED))
    aa = axes * angle
    r = back(axis_angle_to_matrix(to(aa)))
    np.testing.assert_allclose(r, Rotation.from_rotvec(aa).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(back(matrix_to_axis_angle(to(r))), aa, atol=1e-12)
    q = back(axis_angle_to_quaternion(to(aa)))
    np.testing.assert_allclose(q[:, 0], math.cos(angle / 2.0), atol=1e-15)
    np.testing.assert_allclose(back(quaternion_to_axis_angle(to(q))), aa, atol=1e-12)


def test_axis_angle_above_pi_gives_the_equivalent_short_rotation():
    aa = np.array([0.0, 0.0, 1.5 * math.pi])
    np.testing.assert_allclose(matrix_to_axis_angle(axis_angle_to_matrix(aa)),
                               [0.0, 0.0, -0.5 * math.pi], atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(quaternion_to_axis_angle(axis_angle_to_quaternion(aa)),
                               [0.0, 0.0, -0.5 * math.pi], atol=1e-12)  # fmt: skip


# --- known values -------------------------------------------------------------------------------


def test_known_values(backend):
    to, back = backend
    quarter = math.pi / 2.0
    r = back(rot_z(to(np.array(quarter))))
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(back(axis_angle_to_matrix(to(np.array([0.0, 0.0, quarter])))), r,
                               atol=1e-15)  # fmt: skip
    half = math.sqrt(0.5)
    np.testing.assert_allclose(back(matrix_to_quaternion(to(r))), [half, 0.0, 0.0, half],
                               atol=1e-15)  # fmt: skip
    np.testing.assert_allclose(back(matrix_to_axis_angle(to(r))), [0.0, 0.0, quarter], atol=1e-15)
    np.testing.assert_allclose(back(matrix_to_rotation_6d(to(r))), [0, 1, 0, -1, 0, 0], atol=1e-15)


def test_rot_z_accepts_floats_and_batches():
    assert isinstance(rot_z(0.3), np.ndarray) and rot_z(0.3).shape == (3, 3)
    yaws = np.linspace(-3.0, 3.0, 12).reshape(3, 4)
    r = rot_z(yaws)
    assert r.shape == (3, 4, 3, 3)
    np.testing.assert_allclose(r[1, 2], rot_z(yaws[1, 2]))
    np.testing.assert_allclose(r @ r.swapaxes(-1, -2), np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-15)  # fmt: skip


def test_quaternion_multiply_composes_rotations(backend):
    to, back = backend
    r1 = random_rotations(100, seed=1)
    r2 = random_rotations(100, seed=2)
    q = quaternion_multiply(matrix_to_quaternion(to(r1)), matrix_to_quaternion(to(r2)))
    np.testing.assert_allclose(back(quaternion_to_matrix(q)), r1 @ r2, atol=TOL)
    q1 = matrix_to_quaternion(to(r1))
    identity = back(quaternion_multiply(q1, quaternion_conjugate(q1)))
    np.testing.assert_allclose(identity, np.broadcast_to([1.0, 0, 0, 0], (100, 4)), atol=1e-12)
    np.testing.assert_allclose(back(quaternion_to_matrix(quaternion_conjugate(q1))),
                               r1.swapaxes(-1, -2), atol=TOL)  # fmt: skip


def test_rotation_6d_layout_and_gram_schmidt(backend):
    to, back = backend
    r = random_rotations(100, seed=3)
    d6 = back(matrix_to_rotation_6d(to(r)))
    np.testing.assert_array_equal(d6, np.concatenate([r[..., :, 0], r[..., :, 1]], -1))
    # Scaling a1 and adding any multiple of a1 to a2 leaves the Gram-Schmidt result unchanged.
    a1, a2 = d6[:, :3], d6[:, 3:]
    skewed = np.concatenate([2.5 * a1, 0.3 * a2 + 4.0 * a1], -1)
    out = back(rotation_6d_to_matrix(to(skewed)))
    np.testing.assert_allclose(out, r, atol=TOL)
    # An arbitrary 6D vector maps to a rotation whose first column is a1 / |a1|.
    raw = np.random.default_rng(SEED).standard_normal((100, 6))
    out = back(rotation_6d_to_matrix(to(raw)))
    assert_rotations(out)
    np.testing.assert_allclose(out[:, :, 0], raw[:, :3] / np.linalg.norm(raw[:, :3], axis=-1,
                               keepdims=True), atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(np.cross(out[:, :, 0], out[:, :, 1]), out[:, :, 2], atol=1e-12)


# --- yaw ----------------------------------------------------------------------------------------


def test_yaw_from_matrix_follows_scene_convention(backend):
    to, back = backend
    yaws = np.linspace(-math.pi + 0.01, math.pi, 25)
    np.testing.assert_allclose(back(yaw_from_matrix(rot_z(to(yaws)))), yaws, atol=1e-12)
    # Yaw 90 deg faces -x (west); the heading is local +y.
    np.testing.assert_allclose(back(yaw_from_matrix(to(rot_z(math.pi / 2)))), math.pi / 2)
    # A tilt about the heading's own frame does not change the yaw.
    tilted = np.stack([rot_z(y) @ rot_x(0.4) for y in yaws])
    yaw = back(yaw_from_matrix(to(tilted)))
    np.testing.assert_allclose(yaw, yaws, atol=1e-12)
    heading = tilted[:, :2, 1] / np.linalg.norm(tilted[:, :2, 1], axis=-1, keepdims=True)
    np.testing.assert_allclose(facing_vector(yaw), heading, atol=1e-12)


def test_heading_yaw_from_root_uses_body_forward(backend):
    to, back = backend
    np.testing.assert_allclose(back(heading_yaw_from_root(to(BODY_TO_WORLD))), 0.0, atol=1e-15)
    yaws = np.linspace(-3.0, 3.0, 13)
    roots = rot_z(yaws) @ BODY_TO_WORLD
    np.testing.assert_allclose(back(heading_yaw_from_root(to(roots))), yaws, atol=1e-12)


# --- kinds, shapes, dtypes ----------------------------------------------------------------------

CONVERSIONS = [
    (axis_angle_to_matrix, 3, (3, 3)),
    (axis_angle_to_quaternion, 3, (4,)),
    (quaternion_to_matrix, 4, (3, 3)),
    (quaternion_to_axis_angle, 4, (3,)),
    (rotation_6d_to_matrix, 6, (3, 3)),
]


@pytest.mark.parametrize(
    ("fn", "in_dim", "out_tail"), CONVERSIONS, ids=[c[0].__name__ for c in CONVERSIONS]
)
@pytest.mark.parametrize("batch", [(), (5,), (2, 4)])
def test_shapes_kinds_and_numpy_torch_agreement(fn, in_dim, out_tail, batch):
    x = np.random.default_rng(SEED).standard_normal(batch + (in_dim,))
    out_np = fn(x)
    out_t = fn(torch.as_tensor(x))
    assert isinstance(out_np, np.ndarray) and isinstance(out_t, torch.Tensor)
    assert out_np.shape == batch + out_tail and tuple(out_t.shape) == batch + out_tail
    np.testing.assert_allclose(out_t.numpy(), out_np, atol=1e-12)
    assert fn(x.astype(np.float32)).dtype == np.float32
    assert fn(torch.as_tensor(x, dtype=torch.float32)).dtype == torch.float32


@pytest.mark.parametrize(
    "fn", [matrix_to_axis_angle, matrix_to_quaternion, matrix_to_rotation_6d, yaw_from_matrix]
)
@pytest.mark.parametrize("batch", [(), (7,), (2, 3)])
def test_matrix_inputs_shapes_and_agreement(fn, batch):
    r = random_rotations(int(np.prod(batch)), seed=SEED).reshape(batch + (3, 3))
    out_np = fn(r)
    out_t = fn(torch.as_tensor(r))
    assert np.shape(out_np) == tuple(out_t.shape) and np.shape(out_np)[: len(batch)] == batch
    np.testing.assert_allclose(out_t.numpy(), out_np, atol=1e-12)
    assert fn(torch.as_tensor(r, dtype=torch.float32)).dtype == torch.float32


# --- gradients ----------------------------------------------------------------------------------


def test_gradients_are_finite_and_correct_at_zero_rotation():
    aa = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    # R[1, 0] = sin(t) * axis_z + ... ~ aa_z near zero: d/daa = [0, 0, 1].
    (grad,) = torch.autograd.grad(axis_angle_to_matrix(aa)[1, 0], aa)
    torch.testing.assert_close(grad, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    # q = (1, aa / 2) near zero: dq_x/daa = [0.5, 0, 0].
    (grad,) = torch.autograd.grad(axis_angle_to_quaternion(aa)[1], aa)
    torch.testing.assert_close(grad, torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64))

    q = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(quaternion_to_axis_angle(q)[2], q)
    torch.testing.assert_close(grad, torch.tensor([0.0, 0.0, 0.0, 2.0], dtype=torch.float64))

    r = torch.eye(3, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(matrix_to_axis_angle(r).sum(), r)
    assert torch.isfinite(grad).all()
    (grad,) = torch.autograd.grad(matrix_to_quaternion(r).sum(), r)
    assert torch.isfinite(grad).all()


@pytest.mark.parametrize("angle", [0.0, 5e-5, 2e-4, 1.0, math.pi - 1e-3])
def test_gradcheck_across_branches(angle):
    axis = torch.tensor([0.36, -0.48, 0.8], dtype=torch.float64)
    aa = (axis * angle).requires_grad_(True)
    assert torch.autograd.gradcheck(axis_angle_to_matrix, (aa,))
    assert torch.autograd.gradcheck(axis_angle_to_quaternion, (aa,))
    q = axis_angle_to_quaternion(aa.detach()).requires_grad_(True)
    assert torch.autograd.gradcheck(quaternion_to_axis_angle, (q,))
    r = axis_angle_to_matrix(aa.detach()).requires_grad_(True)
    assert torch.autograd.gradcheck(matrix_to_quaternion, (r,))


def test_gradcheck_rotation_6d():
    d6 = torch.randn(4, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(SEED))
    assert torch.autograd.gradcheck(rotation_6d_to_matrix, (d6.requires_grad_(True),))
