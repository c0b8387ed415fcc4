"""The object catalog: every mesh is a closed solid in the object frame, sized and facing +y."""

import numpy as np
import pytest
import trimesh

from hoigen.scene.catalog import BOX_CATEGORY, CATEGORIES, catalog_mesh, closest_category, support_top
from hoigen.scene.mesh import sample_surface

ALL = sorted(CATEGORIES)
WITH_SUPPORT = [c for c in ALL if CATEGORIES[c].support_top is not None]


def test_the_catalog_has_exactly_the_documented_ids():
    assert set(CATEGORIES) == {
        "large_box", "small_box", "plastic_box", "wood_chair", "white_chair", "large_table",
        "small_table", "monitor", "floor_lamp", "clothes_stand", "tripod", "trash_can",
        "suitcase", "tv", "sofa", "bed", "shelf", "door", "desk", "yoga_mat"}
    for cat in CATEGORIES.values():
        assert cat.mass_kg > 0 and cat.description
        assert all(s > 0 for s in cat.default_size)


@pytest.mark.parametrize("category", ALL)
def test_mesh_is_watertight_in_the_object_frame_at_the_default_size(category):
    mesh = catalog_mesh(category)
    assert mesh.is_watertight
    assert mesh.volume > 0
    lo, hi = mesh.bounds
    assert abs(lo[2]) < 1e-6, "bottom at z = 0"
    assert np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-6), "bbox centred in xy"
    assert np.allclose(hi - lo, CATEGORIES[category].default_size, atol=1e-3)


@pytest.mark.parametrize("category", ["wood_chair", "monitor", "sofa", "small_table", "tripod"])
def test_mesh_scales_anisotropically_to_a_given_size(category):
    size = (0.9, 0.4, 1.3)
    mesh = catalog_mesh(category, size)
    assert np.allclose(mesh.extents, size, atol=1e-6)
    assert abs(mesh.bounds[0][2]) < 1e-9
    assert mesh.is_watertight and mesh.volume > 0


def test_meshes_are_cached_but_returned_as_copies():
    a = catalog_mesh("desk")
    a.apply_translation([5.0, 0.0, 0.0])
    b = catalog_mesh("desk")
    assert abs(b.bounds[0][0] + 0.6) < 1e-9
    assert a is not b


def test_box_fallback_and_unknown_category():
    box = catalog_mesh(BOX_CATEGORY, (1.0, 2.0, 0.5))
    assert np.allclose(box.extents, (1.0, 2.0, 0.5))
    assert abs(box.volume - 1.0) < 1e-9
    assert support_top(BOX_CATEGORY, (1.0, 2.0, 0.5)).height_m == 0.5
    with pytest.raises(ValueError):
        catalog_mesh(BOX_CATEGORY)
    with pytest.raises(KeyError):
        catalog_mesh("spaceship")


def _top_hit_z(mesh, x, y):
    origin = np.array([[x, y, mesh.bounds[1][2] + 1.0]])
    locs, _, _ = mesh.ray.intersects_location(origin, np.array([[0.0, 0.0, -1.0]]))
    return locs[:, 2].max() if len(locs) else None


@pytest.mark.parametrize("category", WITH_SUPPORT)
def test_support_top_is_the_highest_surface_over_its_whole_extent(category):
    mesh = catalog_mesh(category)
    top = CATEGORIES[category].support_top
    x0, y0, x1, y1 = top.extent.bounds
    checked = 0
    from shapely.geometry import Point

    for fx in (0.1, 0.3, 0.7, 0.9):
        for fy in (0.1, 0.3, 0.7, 0.9):
            x, y = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
            if not top.extent.contains(Point(x, y)):
                continue
            z = _top_hit_z(mesh, x, y)
            assert z is not None and abs(z - top.height_m) < 2e-3, (x, y, z)
            checked += 1
    assert checked >= 8


def test_support_top_scales_with_the_size():
    top = support_top("large_table", (2.0, 1.0, 1.0))
    assert abs(top.height_m - 1.0) < 1e-12
    assert np.allclose(top.extent.bounds, (-1.0, -0.5, 1.0, 0.5))
    chair = support_top("wood_chair", (0.45, 0.50, 1.80))  # twice as tall: seat twice as high
    assert abs(chair.height_m - 2 * CATEGORIES["wood_chair"].support_top.height_m) < 1e-12
    assert support_top("floor_lamp") is None


def _mean_y_above(mesh, z_frac_lo, z_frac_hi=1.01):
    """Mean y of the surface between two fractions of the height (area-uniform samples)."""
    h = mesh.extents[2]
    v, _ = sample_surface(mesh, 20000, seed=0)
    sel = (v[:, 2] > z_frac_lo * h) & (v[:, 2] < z_frac_hi * h)
    assert sel.sum() > 50
    return v[sel, 1].mean()


@pytest.mark.parametrize("category", ["wood_chair", "white_chair"])
def test_chairs_face_plus_y_with_the_backrest_behind(category):
    mesh = catalog_mesh(category)
    seat = CATEGORIES[category].support_top.height_m
    assert _mean_y_above(mesh, (seat + 0.1) / mesh.extents[2]) < -0.1


def test_sofa_and_bed_have_their_backs_at_minus_y():
    sofa = catalog_mesh("sofa")
    assert _mean_y_above(sofa, 0.7 / 0.85) < -0.2  # above the arms only the backrest remains
    bed = catalog_mesh("bed")
    assert _mean_y_above(bed, 0.7) < -0.9  # the headboard


@pytest.mark.parametrize("category", ["monitor", "tv"])
def test_screens_face_plus_y_with_the_housing_behind(category):
    mesh = catalog_mesh(category)
    screen = _mean_y_above(mesh, 0.9)
    middle = _mean_y_above(mesh, 0.3, 0.6)
    assert screen > 0 and screen > middle + 0.01
    # the screen face is a flat, full-width face looking +y
    n = mesh.face_normals
    front = (n[:, 1] > 0.99) & (mesh.triangles_center[:, 2] > 0.7 * mesh.extents[2])
    assert mesh.area_faces[front].sum() > 0.3 * mesh.extents[0] * mesh.extents[2]


def test_shelf_is_open_at_the_front_and_closed_at_the_back():
    mesh = catalog_mesh("shelf")
    z = 0.25  # middle of the lowest compartment
    hits, _, _ = mesh.ray.intersects_location(np.array([[0.0, 1.0, z]]), np.array([[0.0, -1.0, 0.0]]))
    assert hits[:, 1].max() < -0.1  # the ray from the front first meets the back panel
    hits, _, _ = mesh.ray.intersects_location(np.array([[0.0, -1.0, z]]), np.array([[0.0, 1.0, 0.0]]))
    assert abs(hits[:, 1].min() + mesh.extents[1] / 2) < 1e-6


def test_suitcase_handle_is_at_the_back_and_trash_can_is_open():
    assert _mean_y_above(catalog_mesh("suitcase"), 0.95) < -0.05
    can = catalog_mesh("trash_can")
    assert can.volume < 0.2 * np.pi * 0.15**2 * 0.40  # hollow, not a solid cylinder
    assert isinstance(can, trimesh.Trimesh)


def test_closest_category_hints():
    assert closest_category("floorlamp") == "floor_lamp"
    assert closest_category("Small Box") == "small_box"
    assert closest_category("zzzz") is None
