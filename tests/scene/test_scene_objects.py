"""Object geometry: footprints, posed meshes and support tops at any pose; stacking."""

import math

import numpy as np
import pytest
import shapely
import trimesh

from hoigen.scene import (
    CATEGORIES, object_geometry, parse_scene, resting_on, stacking_order, support_under)
from hoigen.scene.objects import point_in_object, pose_matrix


def scene_with(*objects, room=(6.0, 5.0), human=(0.5, 0.5)):
    return parse_scene({"name": "t", "room": {"size": list(room)},
                        "human": {"position": list(human), "yaw": 0}, "objects": list(objects)},
                       label="t.json")


def test_footprint_posed_mesh_and_support_agree_at_a_turned_pose():
    scene = scene_with({"name": "desk", "category": "desk", "position": [2.0, 3.0, 0.0], "yaw": 90})
    geo = object_geometry(scene, "desk")
    yaw = math.radians(90)
    fp = geo.footprint((2.0, 3.0), yaw)
    assert np.allclose(fp.bounds, (1.7, 2.4, 2.3, 3.6), atol=1e-9)  # 1.2 wide now along y
    posed = geo.posed_mesh((2.0, 3.0, 0.0), yaw)
    assert np.allclose(posed.bounds[:, :2].ravel()[[0, 1, 2, 3]], (1.7, 2.4, 2.3, 3.6), atol=1e-9)
    z, top = geo.world_support((2.0, 3.0, 0.5), yaw)
    assert abs(z - 1.25) < 1e-12 and top.symmetric_difference(fp).area < 1e-9
    assert np.allclose(pose_matrix((2.0, 3.0, 0.5), yaw)[:3, 3], (2.0, 3.0, 0.5))


def test_yaw_turns_the_front_as_the_conventions_say():
    scene = scene_with({"name": "chair", "category": "wood_chair", "position": [2.0, 2.0, 0.0]})
    geo = object_geometry(scene, "chair")
    posed = geo.posed_mesh((2.0, 2.0, 0.0), math.radians(90))  # yaw 90 faces -x (west)
    back = posed.vertices[posed.vertices[:, 2] > 0.7]
    assert back[:, 0].mean() > 2.1  # so the backrest is east of the seat


def test_declared_front_turns_a_catalog_mesh():
    scene = scene_with({"name": "chair", "category": "wood_chair", "front": [1, 0, 0],
                        "position": [2.0, 2.0, 0.0]})
    geo = object_geometry(scene, "chair")
    assert np.allclose(geo.size, (0.50, 0.45, 0.90), atol=1e-9)  # x and y swapped
    back = geo.mesh.vertices[geo.mesh.vertices[:, 2] > 0.7]
    assert back[:, 0].mean() > 0.1  # old -y (the back) is now +x
    assert geo.support is not None and abs(geo.support.z_m - 0.46) < 1e-9
    assert geo.mesh.is_watertight


def test_sizes_scale_mesh_support_and_mass():
    scene = scene_with({"name": "t", "category": "large_table", "size": [2.0, 1.0, 0.9],
                        "position": [3.0, 2.5, 0.0]})
    geo = object_geometry(scene, "t")
    assert np.allclose(geo.mesh.extents, (2.0, 1.0, 0.9))
    assert abs(geo.support.z_m - 0.9) < 1e-12
    default = CATEGORIES["large_table"]
    assert abs(geo.mass_kg - default.mass_kg * (2.0 * 1.0 * 0.9) / np.prod(default.default_size)) < 1e-9


def test_declared_mass_wins():
    scene = scene_with({"name": "b", "category": "large_box", "mass_kg": 12.5, "position": [3, 2, 0]})
    assert object_geometry(scene, "b").mass_kg == 12.5


def test_user_mesh_of_a_known_category_keeps_its_support(tmp_path):
    table = trimesh.creation.box(bounds=[[0, 0, 0], [1.0, 0.5, 0.7]])
    table.export(tmp_path / "table.obj")
    scene = parse_scene({"name": "t", "room": {"size": [6, 5]}, "human": {"position": [0.5, 0.5]},
                         "objects": [{"name": "t", "category": "small_table", "mesh": "table.obj",
                                      "position": [3, 2, 0]}]}, source_dir=tmp_path)
    geo = object_geometry(scene, "t")
    assert abs(geo.support.z_m - 0.7) < 1e-9
    assert np.allclose(geo.support.polygon.bounds, (-0.5, -0.25, 0.5, 0.25), atol=1e-9)


def test_geometry_is_cached_and_follows_edits():
    scene = scene_with({"name": "b", "category": "small_box", "position": [3, 2, 0]})
    a = object_geometry(scene, "b")
    assert object_geometry(scene, "b") is a
    scene.object("b").position = (4.0, 2.0, 0.0)  # pose does not change geometry
    assert object_geometry(scene, "b") is a
    scene.object("b").size = (0.5, 0.5, 0.5)
    assert np.allclose(object_geometry(scene, "b").size, 0.5)


def test_geometry_keeps_one_signed_distance_of_its_mesh():
    from hoigen.scene.mesh import signed_distance

    scene = scene_with({"name": "c", "category": "wood_chair", "position": [3, 2, 0]})
    geo = object_geometry(scene, "c")
    assert geo.sdf is geo.sdf
    pts = np.array([[0.0, 0.0, 0.2], [0.0, 0.0, 2.0], [0.5, 0.5, 0.5]])
    assert np.array_equal(geo.sdf(pts), signed_distance(geo.mesh, pts))
    assert geo.sdf(pts)[1] > 0


def test_band_footprint_sees_only_the_legs_under_a_table():
    scene = scene_with({"name": "t", "category": "large_table", "position": [3.0, 2.5, 0.0]})
    geo = object_geometry(scene, "t")
    legs = geo.footprint((3.0, 2.5, 0.0), 0.0, z_range=(0.1, 0.5))
    assert legs.geom_type == "MultiPolygon" and len(legs.geoms) == 4
    assert abs(legs.area - 4 * 0.06**2) < 1e-6
    assert geo.footprint((3.0, 2.5, 0.0), 0.0, z_range=(1.0, 2.0)).is_empty


def test_stacking_relations_and_order():
    scene = scene_with(
        {"name": "monitor", "category": "monitor", "position": [3.0, 2.5, 0.75]},
        {"name": "desk", "category": "desk", "position": [3.0, 2.5, 0.0]},
        {"name": "shelf", "category": "shelf", "position": [1.0, 4.5, 0.0], "static": True},
        {"name": "box", "category": "small_box", "position": [1.0, 4.5, 1.2]},
    )
    assert resting_on(scene) == {"monitor": "desk", "desk": None, "shelf": None, "box": "shelf"}
    order = stacking_order(scene)
    assert order.index("desk") < order.index("monitor") and order.index("shelf") < order.index("box")
    # a planner can ask about a candidate pose with other objects moved
    assert support_under(scene, "box", position=(3.0, 2.3, 0.75), yaw_deg=0) == "desk"
    assert point_in_object(scene, (3.0, 2.5)) in ("monitor", "desk")
    assert point_in_object(scene, (5.5, 0.5)) is None


def test_footprint_accepts_a_shapely_friendly_position():
    scene = scene_with({"name": "b", "category": "large_box", "position": [3, 2, 0], "yaw": 45})
    geo = object_geometry(scene, "b")
    fp = geo.footprint(np.array([3.0, 2.0, 0.0]), math.radians(45))
    assert isinstance(fp, shapely.geometry.Polygon)
    assert abs(fp.area - 0.60 * 0.45) < 1e-6
    assert fp.centroid.distance(shapely.geometry.Point(3.0, 2.0)) < 1e-6


@pytest.mark.parametrize("category", ["sofa", "bed", "shelf", "tv", "door"])
def test_catalog_footprints_fill_their_bbox_sensibly(category):
    scene = scene_with({"name": "x", "category": category, "position": [3.5, 3.0, 0.0]},
                       room=(7.0, 6.0))
    geo = object_geometry(scene, "x")
    w, d, _ = geo.size
    assert 0.05 * w * d < geo.footprint_local.area <= w * d + 1e-9
