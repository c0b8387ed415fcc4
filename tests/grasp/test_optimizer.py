"""The grasp optimizer: it lowers the energy, grasps a box's side and a thin pole within the
success thresholds, puts two hands on opposite sides of a large box, keeps object samples dense
near the hand, and warns when no candidate passes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
import trimesh

from hoigen.body.hand import flexion_angles, hand_model
from hoigen.body.skeleton import default_body
from hoigen.grasp import GraspRequest, make_grasp_provider
from hoigen.grasp.hand import grasp_hand, pose_hand, surface_points
from hoigen.grasp.optimizer import (
    CONTACT_TOL_M,
    MAX_SAMPLE_SPACING_M,
    PENETRATION_TOL_M,
    START_CLEARANCE_M,
    GraspWarning,
    OptimizedGraspProvider,
    OptimizerConfig,
    _samples_in_ball,
    clear_start,
)
from hoigen.scene.catalog import CATEGORIES, catalog_mesh
from hoigen.scene.mesh import MeshSDF

# Fewer candidates and iterations than the defaults (12 x 200) keep the one-hand test fast.
FAST = OptimizerConfig(iterations=120, candidates=8)
POLE_RADIUS_M = 0.015  # the floor lamp's pole (scene.catalog)


@pytest.fixture(scope="module")
def body():
    return default_body()


def _request(mesh, category="box", **kw):
    size = np.asarray(mesh.extents, float)
    return GraspRequest(mesh, size, category, np.array([0.0, 1.0]), sdf=MeshSDF(mesh), **kw)


@pytest.fixture(scope="module")
def two_hand_large_box(body):
    mesh = catalog_mesh("box", (0.6, 0.45, 0.45))
    provider = make_grasp_provider("optimized")  # the registered provider, default settings
    return mesh, provider.optimize(body, _request(mesh))


def test_two_handed_large_box_passes_with_the_hands_on_opposite_sides(two_hand_large_box):
    _mesh, result = two_hand_large_box
    assert result.passed
    assert result.energy < result.start_energy
    assert "fc" not in result.terms  # two hands: no force closure, as the paper
    left, right = result.grasp.hand("left"), result.grasp.hand("right")
    # The person stands at the front (+y): the left hand on +x, the right on -x, palms facing
    # each other across the box.
    assert left.wrist_t[0] > 0.25 and right.wrist_t[0] < -0.25
    assert left.normal == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)
    assert right.normal == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)
    for oc, x_face in zip(result.hands, (0.3, -0.3)):
        assert np.abs(oc.contact_distance_m).max() <= CONTACT_TOL_M
        assert oc.penetration_m < PENETRATION_TOL_M
        assert np.abs(oc.contacts[:, 0] - x_face).max() <= CONTACT_TOL_M  # on that side face
    assert result.grasp.provider == "optimized" and result.grasp.style == "two_hand"
    assert result.grasp.hand("left").pose.shape == (45,)


def test_one_hand_on_a_box_side_ends_within_the_thresholds(body):
    mesh = trimesh.creation.box(extents=(0.12, 0.3, 0.3))
    mesh.apply_translation([0.0, 0.0, 0.15])
    rule = make_grasp_provider("rule").grasp(body, _request(mesh))
    right = rule.hand("right")
    provider = OptimizedGraspProvider(FAST)
    result = provider.optimize(body, _request(mesh, wrist_start={"right": (right.wrist_R, right.wrist_t)}))
    assert result.passed and result.grasp.sides == ("right",)
    oc = result.hands[0]
    assert np.abs(oc.contact_distance_m).max() <= CONTACT_TOL_M
    assert oc.penetration_m < PENETRATION_TOL_M
    # Palm-side contacts on the box's -x side face, where the right hand was started.
    assert np.abs(oc.contacts[:, 0] + 0.06).max() <= CONTACT_TOL_M
    assert result.energy < result.start_energy
    assert "fc" in result.terms


def test_the_optimizer_lowers_the_energy_with_a_few_iterations(body):
    mesh = catalog_mesh("box", (0.4, 0.3, 0.3))
    provider = OptimizedGraspProvider(OptimizerConfig(iterations=25, candidates=4), seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GraspWarning)  # 25 iterations need not pass
        result = provider.optimize(body, _request(mesh))
    assert result.energy < 0.5 * result.start_energy
    assert result.history[-1] < result.history[0]


def test_no_passing_candidate_returns_the_best_with_a_warning(body):
    mesh = catalog_mesh("box", (0.4, 0.3, 0.3))
    deep = {"right": (np.eye(3), np.array([0.0, 0.0, 0.15]))}  # the hand starts inside the box
    provider = OptimizedGraspProvider(OptimizerConfig(iterations=2, candidates=2))
    with pytest.warns(GraspWarning, match="no optimized grasp of the box met the thresholds"):
        result = provider.optimize(body, _request(mesh, wrist_start=deep))
    assert not result.passed
    assert result.penetration_m > PENETRATION_TOL_M
    assert result.grasp.hands[0].penetration_m == result.penetration_m


def test_a_thin_pole_is_grasped_by_the_wrapped_finger_pads_within_the_thresholds(body):
    size = np.array(CATEGORIES["floor_lamp"].default_size)
    mesh = catalog_mesh("floor_lamp", size)
    request = GraspRequest(mesh, size, "floor_lamp", np.array([0.0, 1.0]), sdf=MeshSDF(mesh))
    config = OptimizerConfig()
    result = OptimizedGraspProvider(config).optimize(body, request)
    assert result.passed and result.grasp.style == "one_hand"
    oc = result.hands[0]
    assert np.abs(oc.contact_distance_m).max() <= CONTACT_TOL_M
    assert oc.penetration_m < PENETRATION_TOL_M
    # The contacts lie on the pole (radius 15 mm about the z axis, below the shade), and the
    # fingers (index .. pinky) are flexed around it.
    radial = np.linalg.norm(oc.contacts[:, :2], axis=1)
    assert np.abs(radial - POLE_RADIUS_M).max() <= CONTACT_TOL_M
    angles = flexion_angles(hand_model(body, "right"), result.grasp.hand("right").pose).reshape(5, 3)
    assert (angles[:4].sum(1) > np.radians(60.0)).all()
    # It stopped at a check once the best candidate passed, or ran to the end.
    run = len(result.history)
    assert run == config.iterations or run % config.check_every == 0


def test_an_early_stop_can_be_switched_off(body):
    mesh = catalog_mesh("box", (0.4, 0.3, 0.3))
    config = OptimizerConfig(iterations=30, candidates=4, stop_check_from=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GraspWarning)
        result = OptimizedGraspProvider(config).optimize(body, _request(mesh))
    assert len(result.history) == 30


def test_object_samples_near_a_hand_on_a_big_face_are_as_dense_as_the_spacing(body):
    # One 2 m face (two triangles): the share of 20,000 samples within 15 cm of its middle is
    # ~1 %, one per 12 mm; they are redrawn to one per MAX_SAMPLE_SPACING_M.
    mesh = trimesh.creation.box(extents=(2.0, 2.0, 0.5))
    centre, radius = np.array([0.0, 0.0, 0.25]), 0.15
    near = _samples_in_ball(mesh, centre, radius, 20_000, seed=0)
    assert np.linalg.norm(near - centre, axis=1).max() < radius
    expected = np.pi * radius**2 / MAX_SAMPLE_SPACING_M**2  # the face's area inside the ball / spacing^2
    assert len(near) == pytest.approx(expected, rel=0.1)


def test_a_start_sunk_into_a_face_is_moved_out_along_its_normal(body):
    # The flat right hand (palm toward -y at rest) 10 mm deep in the +y face of a big box: it
    # comes out straight along +y, its deepest point just outside the face.
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    sdf = MeshSDF(mesh)
    hand = grasp_hand(body, "right")
    flat = surface_points(hand, pose_hand(hand, torch.eye(3), torch.zeros(3), torch.zeros(15))).numpy()
    t0 = np.array([0.0, 0.5 - flat[:, 1].min() - 0.010, 0.0])
    t = clear_start(hand, sdf, np.eye(3), t0)
    assert t[[0, 2]] == pytest.approx(t0[[0, 2]], abs=1e-6)
    moved = surface_points(hand, pose_hand(hand, torch.eye(3), torch.as_tensor(t, dtype=torch.float32),
                                           torch.zeros(15))).numpy()
    assert sdf(moved).min() == pytest.approx(START_CLEARANCE_M, abs=2e-4)
