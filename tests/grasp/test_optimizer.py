"""The grasp optimizer: it lowers the energy, grasps a box's side within the success thresholds,
puts two hands on opposite sides of a large box, and warns when no candidate passes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.grasp import GraspRequest, make_grasp_provider
from hoigen.grasp.optimizer import (
    CONTACT_TOL_M,
    PENETRATION_TOL_M,
    GraspWarning,
    OptimizedGraspProvider,
    OptimizerConfig,
)
from hoigen.scene.catalog import catalog_mesh
from hoigen.scene.mesh import MeshSDF


# Fewer candidates and iterations than the defaults (12 x 200) keep the one-hand test fast.
FAST = OptimizerConfig(iterations=120, candidates=8)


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
    mesh, result = two_hand_large_box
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
