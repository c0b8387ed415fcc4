"""The wrap start: fingers curl as far as they go without entering the object, and all the way
where nothing is in reach."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hoigen.body.hand import hand_model
from hoigen.body.skeleton import default_body
from hoigen.grasp import GraspRequest, make_grasp_provider
from hoigen.grasp.hand import grasp_hand, pose_hand, surface_points
from hoigen.grasp.wrap import (
    WRAP_CLEARANCE_M,
    WRAP_CURL_STEPS,
    WRAP_MAX_OF_CLOSED,
    wrap_angles,
)
from hoigen.scene.catalog import CATEGORIES, catalog_mesh
from hoigen.scene.mesh import MeshSDF


@pytest.fixture(scope="module")
def body():
    return default_body()


def _finger_gaps(hand, sdf, R, t, angles):
    """The smallest surface distance (5,) of each finger's points, in finger order."""
    pose = pose_hand(hand, torch.as_tensor(R, dtype=hand.points.dtype), torch.as_tensor(t, dtype=hand.points.dtype),
                     torch.as_tensor(angles, dtype=hand.points.dtype))
    pts = surface_points(hand, pose).numpy()
    d = sdf(pts)
    frame = hand.point_frame.numpy()
    return np.array([d[(frame >= 1 + 3 * f) & (frame <= 3 + 3 * f)].min() for f in range(5)])


def test_with_nothing_in_reach_every_finger_curls_all_the_way(body):
    sdf = MeshSDF(trimesh.creation.box(extents=(0.2, 0.2, 0.2)))
    hand, closed = grasp_hand(body, "right"), hand_model(body, "right").closed_rad
    angles = wrap_angles(hand, sdf, np.eye(3), np.array([1.0, 0.0, 0.0]), closed)
    assert angles == pytest.approx(WRAP_MAX_OF_CLOSED * closed)


def test_fingers_wrap_a_pole_up_to_the_surface_and_no_further(body):
    size = np.array(CATEGORIES["floor_lamp"].default_size)
    mesh = catalog_mesh("floor_lamp", size)
    sdf = MeshSDF(mesh)
    rule = make_grasp_provider("rule").grasp(body, GraspRequest(mesh, size, "floor_lamp", np.array([0.0, 1.0]),
                                                                sdf=sdf))
    hg = rule.hands[0]
    hand, closed = grasp_hand(body, hg.side), hand_model(body, hg.side).closed_rad
    angles = wrap_angles(hand, sdf, hg.wrist_R, hg.wrist_t, closed)
    curl = (angles / closed).reshape(5, 3)[:, 0]  # each finger's curl s (its joints are s * closed)
    assert np.allclose(angles.reshape(5, 3), curl[:, None] * closed.reshape(5, 3))
    assert (curl[:4] > 0.2).all()  # index .. pinky pre-flexed around the pole (thumb order: last)
    gaps = _finger_gaps(hand, sdf, hg.wrist_R, hg.wrist_t, angles)
    assert (gaps >= WRAP_CLEARANCE_M).all()
    # One curl step further and each finger not at the limit would be closer than the clearance.
    step = WRAP_MAX_OF_CLOSED / (WRAP_CURL_STEPS - 1)
    further = np.repeat(np.minimum(curl + step, WRAP_MAX_OF_CLOSED), 3) * closed
    gaps_further = _finger_gaps(hand, sdf, hg.wrist_R, hg.wrist_t, further)
    below_limit = curl < WRAP_MAX_OF_CLOSED - 1e-9
    assert below_limit[:4].all()
    assert (gaps_further[below_limit] < WRAP_CLEARANCE_M).all()
