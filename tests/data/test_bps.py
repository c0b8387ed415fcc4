"""BPS: the seeded basis, exact nearest-surface deltas on a unit cube against hand-computed
values, rotation handling, and the on-disk cache."""

import numpy as np
import pytest
import trimesh

from hoigen.data.bps import BPS_POINTS, BPSCache, SurfaceIndex, basis_points, bps_deltas
from hoigen.geometry.rotations import rot_z


def unit_cube(lift: float = 0.0):
    return trimesh.creation.box((1.0, 1.0, 1.0)).apply_translation((0, 0, lift))


def test_basis_is_seeded_and_uniform_in_the_unit_ball():
    b = basis_points()
    assert b.shape == (BPS_POINTS, 3) and np.array_equal(b, basis_points())
    assert not np.array_equal(b, basis_points(seed=1))
    r = np.linalg.norm(b, axis=1)
    assert r.max() <= 1.0
    assert abs(r.mean() - 0.75) < 0.02  # E|x| = 3/4 R for a uniform ball
    assert abs((r < 0.5).mean() - 0.125) < 0.03  # volume fraction (1/2)^3


@pytest.mark.parametrize("lift", [0.0, 0.5])  # centred, or bottom-centre origin like the catalog
def test_unit_cube_deltas_are_the_hand_computed_ones(lift):
    basis = np.array([[0.0, 0.0, 0.9],    # above the top face: straight down 0.4
                      [0.8, 0.8, 0.0],    # off a vertical edge: to (0.5, 0.5, 0)
                      [0.9, 0.9, 0.9],    # off a corner
                      [0.1, 0.2, 0.3],    # inside: to the nearest face, z = 0.5
                      [-0.9, 0.0, 0.0]])  # beside the -x face
    expected = np.array([[0.0, 0.0, -0.4], [-0.3, -0.3, 0.0], [-0.4, -0.4, -0.4], [0.0, 0.0, 0.2],
                         [0.4, 0.0, 0.0]])
    d = bps_deltas(SurfaceIndex(unit_cube(lift)), np.eye(3), basis)
    np.testing.assert_allclose(d, expected, atol=1e-12)


def test_full_basis_on_the_unit_cube_is_exact():
    b = basis_points()
    d = bps_deltas(SurfaceIndex(unit_cube()), np.eye(3), b)
    inside = np.all(np.abs(b) < 0.5, 1)
    q = np.clip(b, -0.5, 0.5)
    axis = np.abs(b[inside]).argmax(1)
    q[inside, axis] = 0.5 * np.sign(b[inside, axis])
    np.testing.assert_allclose(b + d, q, atol=1e-12)


def test_deltas_are_in_the_posed_frame():
    box = trimesh.creation.box((2.0, 1.0, 0.5))  # long along its own x
    d = bps_deltas(SurfaceIndex(box), rot_z(np.pi / 2), np.array([[0.0, 1.2, 0.0]]))
    # turned 90 degrees its long side runs along world y: the end face is at y = 1
    np.testing.assert_allclose(d, [[0.0, -0.2, 0.0]], atol=1e-12)


def test_cache_computes_each_pose_once(tmp_path):
    cache = BPSCache(tmp_path / "bps")
    cube = unit_cube(0.5)
    a = cache.get(cube, rot_z(0.3))
    b = cache.get(cube, rot_z(0.3))
    c = cache.get(cube.copy(), rot_z(0.3))  # the same geometry is the same key
    assert (cache.misses, cache.hits) == (1, 2) and np.array_equal(a, b) and np.array_equal(a, c)
    cache.get(cube, rot_z(0.4))
    assert len(list((tmp_path / "bps").glob("*.npy"))) == 2
    fresh = BPSCache(tmp_path / "bps")  # a second epoch, another process
    np.testing.assert_array_equal(fresh.get(cube, rot_z(0.3)), a)
    assert (fresh.misses, fresh.hits) == (0, 1)
    next((tmp_path / "bps").glob("*.npy")).write_bytes(b"damaged")
    fresh.get(cube, rot_z(0.3)), fresh.get(cube, rot_z(0.4))
    assert fresh.misses == 1  # the damaged entry is recomputed


def test_nearest_points_match_the_exact_query_on_a_catalog_mesh():
    from hoigen.scene.catalog import catalog_mesh

    mesh = catalog_mesh("wood_chair")
    index = SurfaceIndex(mesh)
    p = basis_points() + index.centre
    exact = trimesh.proximity.closest_point(mesh, p)[1]
    np.testing.assert_allclose(index.distance(p), exact, atol=2e-4)
