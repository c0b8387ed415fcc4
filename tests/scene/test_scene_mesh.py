"""Mesh utilities: signed distance (positive outside), surface samples, footprints, user meshes."""

import numpy as np
import pytest
import shapely
import trimesh
from shapely.geometry import Polygon

from hoigen.errors import SceneError
from hoigen.scene.catalog import catalog_mesh
from hoigen.scene.mesh import (
    MeshSDF, fit_to_size, footprint_polygon, load_user_mesh, sample_surface, signed_distance)


@pytest.fixture()
def unit_box():
    return trimesh.creation.box(extents=(1.0, 1.0, 1.0))  # centred at the origin


def test_signed_distance_is_positive_outside_and_negative_inside(unit_box):
    pts = np.array([
        [0.0, 0.0, 0.0],  # centre: 0.5 inside
        [0.25, 0.0, 0.0],  # 0.25 from the +x face
        [1.0, 0.0, 0.0],  # 0.5 outside the +x face
        [1.0, 1.0, 0.0],  # outside an edge
        [1.0, 1.0, 1.0],  # outside a corner
        [0.5, 0.1, -0.2],  # on the surface
    ])
    expected = [-0.5, -0.25, 0.5, np.sqrt(0.5), np.sqrt(0.75), 0.0]
    sd = signed_distance(unit_box, pts)
    assert np.allclose(sd, expected, atol=1e-9)
    # trimesh's own convention is the opposite sign
    assert np.allclose(sd[:5], -trimesh.proximity.signed_distance(unit_box, pts[:5]), atol=1e-9)


def test_signed_distance_keeps_batch_shape(unit_box):
    pts = np.zeros((2, 3, 3))
    pts[1, :, 0] = 2.0
    sd = signed_distance(unit_box, pts)
    assert sd.shape == (2, 3)
    assert np.allclose(sd[0], -0.5) and np.allclose(sd[1], 1.5)
    assert signed_distance(unit_box, np.zeros((0, 3))).shape == (0,)


def test_signed_distance_matches_trimesh_on_a_catalog_mesh():
    mesh = catalog_mesh("white_chair")
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.4, 0.4, (400, 3)) + [0.0, 0.0, 0.45]
    ours = signed_distance(mesh, pts)
    theirs = -trimesh.proximity.signed_distance(mesh, pts)
    assert np.abs(ours - theirs).max() < 1e-6


@pytest.mark.parametrize("category", ["large_box", "wood_chair", "floor_lamp"])
def test_mesh_sdf_matches_trimesh_and_restricts_exactly_near_its_centre(category):
    mesh = catalog_mesh(category)
    rng = np.random.default_rng(0)
    surface, _ = trimesh.sample.sample_surface(mesh, 300, seed=1)
    pts = np.concatenate([
        rng.random((300, 3)) * mesh.extents * 1.2 - mesh.extents * np.array([0.6, 0.6, 0.1]),
        surface + rng.normal(scale=0.004, size=surface.shape),  # near the surface, both sides
    ])
    sdf = MeshSDF(mesh)
    # trimesh's closest point is off by up to ~25 um at some points just inside a box face
    np.testing.assert_allclose(sdf(pts), -trimesh.proximity.signed_distance(mesh, pts), atol=5e-5)
    assert np.array_equal(sdf(pts), signed_distance(mesh, pts))
    near = sdf.restricted(surface[0], 0.1)
    close = np.linalg.norm(pts - surface[0], axis=1) < 0.05
    assert len(near.tri) < len(sdf.tri)
    assert np.array_equal(near(pts[close]), sdf(pts[close]))


def test_signed_distance_on_a_big_mesh_uses_the_tree_path():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)  # 20480 faces
    sd = signed_distance(sphere, np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    assert np.allclose(sd, [-1.0, 1.0], atol=2e-3)


def test_surface_samples_are_deterministic_on_the_surface_with_outward_unit_normals():
    mesh = catalog_mesh("small_table")
    p1, n1 = sample_surface(mesh, 500, seed=7)
    p2, n2 = sample_surface(mesh, 500, seed=7)
    p3, _ = sample_surface(mesh, 500, seed=8)
    assert p1.shape == (500, 3) and n1.shape == (500, 3)
    assert np.array_equal(p1, p2) and np.array_equal(n1, n2)
    assert not np.array_equal(p1, p3)
    assert np.allclose(np.linalg.norm(n1, axis=1), 1.0, atol=1e-9)
    assert np.abs(signed_distance(mesh, p1)).max() < 1e-6
    assert (signed_distance(mesh, p1 + 1e-3 * n1) > 0).all()


def test_footprint_of_a_rotated_box():
    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    angle = np.radians(30)
    box.apply_transform(trimesh.transformations.rotation_matrix(angle, [0, 0, 1]))
    box.apply_translation([3.0, 1.0, 0.0])
    fp = footprint_polygon(box)
    assert abs(fp.area - 2.0) < 1e-6
    rect = shapely.affinity.translate(
        shapely.affinity.rotate(shapely.geometry.box(-1, -0.5, 1, 0.5), angle, origin=(0, 0),
                                use_radians=True), 3.0, 1.0)
    assert fp.hausdorff_distance(rect) < 1e-6


def test_footprint_follows_an_l_shape_not_its_convex_hull():
    a = trimesh.creation.box(bounds=[[0, 0, 0], [2, 1, 1]])
    b = trimesh.creation.box(bounds=[[0, 0, 0], [1, 2, 1]])
    ell = trimesh.boolean.union([a, b], engine="manifold")
    fp = footprint_polygon(ell)
    assert abs(fp.area - 3.0) < 1e-6
    assert not fp.contains(shapely.geometry.Point(1.5, 1.5))


def test_footprint_of_separate_parts():
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    b = trimesh.creation.box(bounds=[[3, 0, 0], [4, 1, 1]])
    both = trimesh.util.concatenate([a, b])
    hull = footprint_polygon(both)
    assert isinstance(hull, Polygon) and abs(hull.area - 4.0) < 1e-6
    parts = footprint_polygon(both, single=False)
    assert parts.geom_type == "MultiPolygon" and abs(parts.area - 2.0) < 1e-6


def test_fit_to_size_moves_to_bottom_centre_and_scales():
    mesh = trimesh.creation.box(bounds=[[1, 2, 3], [2, 4, 7]])
    fit_to_size(mesh, (0.5, 0.5, 1.0))
    assert np.allclose(mesh.bounds, [[-0.25, -0.25, 0.0], [0.25, 0.25, 1.0]])


def _bumped_box_obj(path, offset):
    """A 0.4 x 0.2 x 0.3 box with a bump on its +x face, written off-centre as OBJ."""
    body = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.4, 0.2, 0.3]])
    bump = trimesh.creation.box(bounds=[[0.4, 0.05, 0.1], [0.5, 0.15, 0.2]])
    mesh = trimesh.boolean.union([body, bump], engine="manifold")
    mesh.apply_translation(offset)
    mesh.export(path)


def test_user_mesh_round_trip_is_recentred_and_turned_to_face_plus_y(tmp_path):
    path = tmp_path / "thing.obj"
    _bumped_box_obj(path, (5.0, 3.0, 2.0))
    mesh = load_user_mesh(path, front=[1.0, 0.0, 0.0])  # the bump side is the front
    lo, hi = mesh.bounds
    assert abs(lo[2]) < 1e-9
    assert np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)
    assert np.allclose(hi - lo, (0.2, 0.5, 0.3), atol=1e-9)  # x and y swapped by the turn
    # the bump now sticks out at +y
    far = mesh.vertices[mesh.vertices[:, 1] > hi[1] - 1e-9]
    assert len(far) >= 4 and np.allclose(far[:, 2].mean(), 0.15, atol=1e-9)
    assert mesh.is_watertight
    plain = load_user_mesh(path)
    assert np.allclose(plain.extents, (0.5, 0.2, 0.3), atol=1e-9)


def test_user_mesh_errors(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_user_mesh(tmp_path / "missing.obj")
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\x01 this is not a mesh \xff")
    with pytest.raises(SceneError, match="garbage.ply"):
        load_user_mesh(garbage)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\n")
    with pytest.raises(SceneError, match="empty.obj"):
        load_user_mesh(empty)
