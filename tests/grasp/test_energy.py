"""Each grasp energy term against values worked out by hand on a box and a sphere."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hoigen.body.hand import hand_model, hand_points_from_angles
from hoigen.body.skeleton import default_body
from hoigen.grasp.energy import (
    EnergyWeights,
    capsule_depth,
    contact_distance_energy,
    force_closure_energy,
    penetration_energy,
    pose_prior_energy,
    self_penetration_energy,
    total_energy,
    wrist_move_energy,
)
from hoigen.grasp.hand import grasp_hand, pose_hand, surface_points
from hoigen.grasp.optimizer import SurfaceSamples, _signed_distance
from hoigen.scene.mesh import MeshSDF

T = torch.float64


def t(x):
    return torch.as_tensor(np.asarray(x, float), dtype=T)


@pytest.fixture(scope="module")
def box():
    return MeshSDF(trimesh.creation.box(extents=(0.4, 0.4, 0.4)))  # faces at +-0.2


@pytest.fixture(scope="module")
def sphere():
    return MeshSDF(trimesh.creation.icosphere(subdivisions=4, radius=0.1))


def test_contact_distance_on_a_box_is_the_sum_of_absolute_distances_with_the_face_normal_as_gradient(box):
    x = t([[0.25, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, -0.21, 0.0]]).requires_grad_(True)
    d, n = _signed_distance(box, x)
    assert d.detach().numpy() == pytest.approx([0.05, -0.1, 0.01], abs=1e-9)
    e = contact_distance_energy(d)
    assert float(e.detach()) == pytest.approx(0.05 + 0.1 + 0.01, abs=1e-9)
    (g,) = torch.autograd.grad(e, x)
    # d|d|/dx: outward normal for points outside, minus it inside (the point at z = 0.1 is
    # nearest to the top face z = 0.2).
    assert g.numpy() == pytest.approx(np.array([[1, 0, 0], [0, 0, -1], [0, -1, 0]], float), abs=1e-9)
    assert n.numpy() == pytest.approx(np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float), abs=1e-9)


def test_contact_distance_on_a_sphere(sphere):
    x = t([[0.2, 0.0, 0.0], [0.0, 0.0, 0.05]])
    d, n = _signed_distance(sphere, x)
    # The icosphere is within 0.5 mm of the true sphere of radius 0.1.
    assert d.numpy() == pytest.approx([0.1, -0.05], abs=5e-4)
    assert float(contact_distance_energy(d)) == pytest.approx(0.15, abs=1e-3)
    # Radial up to the tilt of the icosphere's facets (under 3 deg at this subdivision).
    assert n.numpy() == pytest.approx(np.array([[1, 0, 0], [0, 0, 1]], float), abs=0.05)


def test_force_closure_is_zero_for_balanced_contacts_and_the_net_wrench_otherwise():
    # Box: two opposite contacts on x = +-0.2, normals along x: balanced.
    x = t([[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]])
    n = t([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    assert float(force_closure_energy(x, n)) == pytest.approx(0.0, abs=1e-12)
    # Sphere: three contacts 120 deg apart on the equator, radial normals: balanced.
    a = np.radians([0.0, 120.0, 240.0])
    ring = np.stack([np.cos(a), np.sin(a), np.zeros(3)], 1)
    assert float(force_closure_energy(t(0.1 * ring), t(ring))) == pytest.approx(0.0, abs=1e-12)
    # One contact at (0.2, 0, 0.1) pushing along x: force 1, torque (0, 0.1, 0) -> 1 + 0.01.
    e = force_closure_energy(t([[0.2, 0.0, 0.1]]), t([[1.0, 0.0, 0.0]]))
    assert float(e) == pytest.approx(1.01, abs=1e-12)
    # Batched: (2, K, 3) -> (2,)
    both = force_closure_energy(t([[[0.2, 0, 0], [-0.2, 0, 0]], [[0.2, 0, 0.1], [0.2, 0, 0.1]]]),
                                t([[[1, 0, 0], [-1, 0, 0]], [[1, 0, 0], [1, 0, 0]]]))
    assert both.numpy() == pytest.approx([0.0, 4.0 * 1.01], abs=1e-12)


def test_penetration_sums_the_depth_of_surface_samples_inside_the_capsules():
    capsule = t([[[0.2, 0.0, 0.0], [0.2, 0.1, 0.0]]])  # along a box's x = 0.2 face, radius 1 cm
    r = t([0.01])
    samples = t([
        [0.2, 0.05, 0.0],  # on the axis: 1 cm deep
        [0.2, 0.05, 0.006],  # 6 mm off the axis: 4 mm deep
        [0.2, -0.004, 0.0],  # 4 mm beyond the start cap: 6 mm deep
        [0.2, 0.05, 0.02],  # outside
    ])
    assert capsule_depth(samples, capsule, r).numpy() == pytest.approx([0.01, 0.004, 0.006, 0.0], abs=1e-12)
    assert float(penetration_energy(samples, capsule, r)) == pytest.approx(0.02, abs=1e-12)
    # Sphere surface samples against a ball (a zero-length capsule) of radius 2 cm at (0.1, 0, 0):
    # the sample there is 2 cm deep, one 1.5 cm away on the sphere is 5 mm deep, the pole is out.
    ball = t([[[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]]])
    p = 0.1 * np.array([[1.0, 0.0, 0.0], [np.cos(0.15), np.sin(0.15), 0.0], [0.0, 0.0, 1.0]])
    depth = 0.02 - np.linalg.norm(p - [0.1, 0.0, 0.0], axis=1).clip(max=0.02)
    assert float(penetration_energy(t(p), ball, t([0.02]))) == pytest.approx(depth.sum(), abs=1e-12)
    assert depth[1] == pytest.approx(0.02 - 0.1 * 2 * np.sin(0.075), abs=1e-12)


def test_culled_penetration_equals_the_full_sum_and_its_gradient():
    gen = torch.Generator().manual_seed(0)
    samples = torch.rand(2000, 3, generator=gen, dtype=T) * 0.2
    ends = (torch.rand(5, 7, 2, 3, generator=gen, dtype=T) * 0.2).requires_grad_(True)
    radius = 0.01 + 0.02 * torch.rand(7, generator=gen, dtype=T)
    full = penetration_energy(samples, ends, radius)
    near = SurfaceSamples(samples.numpy(), "cpu", T)
    culled = near.depth(ends, radius)
    assert culled.detach().numpy() == pytest.approx(full.detach().numpy(), abs=1e-12)
    assert float(full.sum().detach()) > 0
    (g_full,) = torch.autograd.grad(full.sum(), ends)
    (g_culled,) = torch.autograd.grad(near.depth(ends, radius).sum(), ends)
    assert g_culled.numpy() == pytest.approx(g_full.numpy(), abs=1e-12)


def test_self_penetration_counts_overlaps_of_sphere_pairs():
    centres = t([[0.0, 0.0, 0.0], [0.015, 0.0, 0.0], [0.1, 0.0, 0.0]])
    radius = t([0.01, 0.01, 0.01])
    pairs = torch.tensor([[0, 1], [0, 2], [1, 2]])
    assert float(self_penetration_energy(centres, radius, pairs)) == pytest.approx(0.005, abs=1e-12)
    assert float(self_penetration_energy(centres, radius, pairs[1:])) == 0.0


def test_pose_prior_is_the_mean_squared_z_score_plus_limit_violations():
    mean, std = t(np.full(15, 0.3)), t(np.full(15, 0.5))
    lower, upper = t(np.full(15, -0.2)), t(np.full(15, 1.5))
    assert float(pose_prior_energy(mean, mean, std, lower, upper)) == pytest.approx(0.0)
    assert float(pose_prior_energy(mean + std, mean, std, lower, upper)) == pytest.approx(1.0)
    angles = mean.clone()
    angles[3] = 1.6  # 0.1 beyond the limit; z = 2.6
    assert float(pose_prior_energy(angles, mean, std, lower, upper)) == pytest.approx(2.6**2 / 15 + 0.1)


def test_wrist_move_is_quadratic_in_move_and_turn():
    e = wrist_move_energy(t([0.05, 0.0, 0.0]), t([0.0, 0.0, 0.35]), 0.05, 0.35)
    assert float(e) == pytest.approx(2.0)
    e = wrist_move_energy(t([[0.0, 0.03, 0.04], [0, 0, 0]]), t([[0, 0, 0], [0, 0.7, 0]]), 0.05, 0.35)
    assert e.numpy() == pytest.approx([1.0, 4.0])


def test_total_energy_uses_the_papers_weights_and_skips_missing_terms():
    terms = {"dis": t(0.01), "pen": t(0.002), "spen": t(0.1), "prior": t(0.5), "wrist": t(0.25)}
    assert float(total_energy(terms, EnergyWeights())) == pytest.approx(1.0 + 0.2 + 1.0 + 0.5 + 0.25)
    assert float(total_energy({**terms, "fc": t(0.3)}, EnergyWeights())) == pytest.approx(3.25)


def test_grasp_hand_fk_matches_the_body_hand_model_and_the_left_hand_mirrors_the_right():
    body = default_body()
    gen = np.random.default_rng(0)
    angles = gen.uniform(0, 1.2, 15)
    R = trimesh.transformations.rotation_matrix(0.7, [0.3, 1.0, 0.2])[:3, :3]
    tr = np.array([0.1, -0.2, 0.5])
    for side in ("left", "right"):
        gh = grasp_hand(body, side, dtype=T)
        pose = pose_hand(gh, t(R), t(tr), t(angles))
        ours = surface_points(gh, pose).numpy()
        ref = hand_points_from_angles(hand_model(body, side), angles, R, tr)
        assert ours == pytest.approx(ref, abs=1e-9)
        some = torch.tensor([3, 40, 100])
        assert surface_points(gh, pose, some).numpy() == pytest.approx(ref[[3, 40, 100]], abs=1e-9)
    left, right = grasp_hand(body, "left", dtype=T), grasp_hand(body, "right", dtype=T)
    eye = torch.eye(3, dtype=T)
    flat_l = pose_hand(left, eye, t(np.zeros(3)), t(np.zeros(15))).capsules
    flat_r = pose_hand(right, eye, t(np.zeros(3)), t(np.zeros(15))).capsules
    assert flat_l.numpy() == pytest.approx(flat_r.numpy() * [-1.0, 1.0, 1.0], abs=1e-9)
    # Contact candidates are on the palm side, and the flat hand does not touch itself.
    assert bool(right.candidates.numel()) and len(right.candidates) < len(right.points)
    flat = pose_hand(right, eye, t(np.zeros(3)), t(np.zeros(15)))
    assert float(self_penetration_energy(flat.spheres, right.sphere_radius, right.sphere_pairs)) == 0.0
