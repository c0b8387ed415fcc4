"""scene.json validation: every user mistake is one SceneError sentence naming file, entry, field."""

import copy
import json

import numpy as np
import pytest
import trimesh

from hoigen.errors import SceneError
from hoigen.scene import load_scene, object_geometry, parse_scene


def base_scene() -> dict:
    return {
        "name": "office",
        "room": {"size": [6.0, 5.0]},
        "human": {"position": [0.8, 0.8], "yaw": 90},
        "objects": [
            {"name": "desk", "category": "desk", "position": [3.0, 2.5, 0.0]},
            {"name": "monitor", "category": "monitor", "position": [3.0, 2.6, 0.75]},
            {"name": "chair", "category": "wood_chair", "position": [3.0, 1.8, 0.0]},
            {"name": "box", "category": "small_box", "position": [1.5, 3.5, 0.0], "yaw": 20},
            {"name": "mat", "category": "yoga_mat", "position": [5.0, 2.5, 0.0], "static": True},
        ],
    }


def check(data, label="office.json", source_dir=None):
    return parse_scene(data, source_dir=source_dir, label=label)


def error_of(mutate, label="office.json") -> str:
    data = base_scene()
    mutate(data)
    with pytest.raises(SceneError) as info:
        check(data, label)
    msg = str(info.value)
    assert msg.startswith(f"scene {label}") or msg.startswith(f"scene file {label}")
    assert msg.endswith(".") and "\n" not in msg
    return msg


def box(data):
    return data["objects"][3]


def test_the_base_scene_is_valid():
    scene = check(base_scene())
    assert scene.object("monitor").position == (3.0, 2.6, 0.75)
    assert scene.object("box").static is False and scene.object("mat").static is True
    assert scene.human.yaw == 90 and scene.room.size == (6.0, 5.0)


# --- file level -----------------------------------------------------------------------------


def test_malformed_json_names_file_line_and_column(tmp_path):
    path = tmp_path / "office.json"
    path.write_text('{\n  "name": "office",\n  "room": {"size": [6, 5],}\n}\n')
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert str(path) in msg and "line 3" in msg and "column" in msg and "not valid JSON" in msg


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_scene(tmp_path / "nope.json")


def test_top_level_must_be_an_object():
    with pytest.raises(SceneError, match="must be a JSON object"):
        parse_scene([1, 2, 3], label="office.json")


def test_missing_top_level_field():
    msg = error_of(lambda d: d.pop("room"))
    assert "missing field 'room'" in msg


def test_unknown_top_level_field():
    msg = error_of(lambda d: d.update(lights=3))
    assert "unknown field 'lights'" in msg


def test_missing_name_defaults_to_the_file_stem():
    data = base_scene()
    del data["name"]
    assert check(data, label="rooms/my_office.json").name == "my_office"


# --- object fields ----------------------------------------------------------------------------


def test_missing_object_field():
    msg = error_of(lambda d: box(d).pop("category"))
    assert "objects[3] ('box')" in msg and "missing field 'category'" in msg


def test_unknown_object_field():
    msg = error_of(lambda d: box(d).update(colour="red"))
    assert "objects[3] ('box')" in msg and "unknown field 'colour'" in msg and "mass_kg" in msg


@pytest.mark.parametrize("size", [[0.3, -0.2, 0.2], [0.3, 0.0, 0.2], [0.3, 0.2], [0.3, 0.2, 0.1, 1.0],
                                  [float("nan"), 0.2, 0.2], [float("inf"), 0.2, 0.2],
                                  [True, 0.2, 0.2], ["0.3", 0.2, 0.2], "big"])
def test_bad_size(size):
    msg = error_of(lambda d: box(d).update(size=size))
    assert msg.startswith("scene office.json: objects[3] ('box'): size must be three positive "
                          "numbers [width, depth, height] in metres")


def test_bad_position_lengths_and_values():
    msg = error_of(lambda d: box(d).update(position=[1.0, 2.0]))
    assert "objects[3] ('box')" in msg and "position must be three finite numbers" in msg
    msg = error_of(lambda d: box(d).update(position=[1.0, float("nan"), 0.0]))
    assert "position must be three finite numbers" in msg
    msg = error_of(lambda d: box(d).update(position=[1.0, 2.0, -0.1]))
    assert "position[2]" in msg and "below the floor" in msg


def test_bad_yaw_static_mass_front():
    assert "yaw must be a finite number" in error_of(lambda d: box(d).update(yaw="90"))
    assert "static must be true or false" in error_of(lambda d: box(d).update(static="yes"))
    assert "mass_kg must be a positive" in error_of(lambda d: box(d).update(mass_kg=-2))
    assert "front must be" in error_of(lambda d: box(d).update(front=[0, 0, 1]))
    assert "front must be" in error_of(lambda d: box(d).update(front=[0, 0, 0]))
    assert "name must be a non-empty" in error_of(lambda d: box(d).update(name=" "))


def test_object_entry_that_is_not_an_object():
    msg = error_of(lambda d: d["objects"].append("lamp"))
    assert "objects[5]" in msg and "must be a JSON object" in msg


def test_duplicate_names():
    msg = error_of(lambda d: box(d).update(name="desk"))
    assert "objects[3] ('desk')" in msg and "already used by objects[0]" in msg


def test_unknown_category_without_size_or_mesh():
    msg = error_of(lambda d: box(d).update(category="floorlamp"))
    assert "objects[3] ('box')" in msg and "unknown category 'floorlamp'" in msg
    assert "'floor_lamp'" in msg and "size" in msg and "mesh" in msg


def test_unknown_category_with_size_is_a_box():
    data = base_scene()
    box(data).update(category="crate", size=[0.5, 0.4, 0.3])
    scene = check(data)
    geo = object_geometry(scene, "box")
    assert geo.source == "box" and np.allclose(geo.mesh.extents, (0.5, 0.4, 0.3))
    assert geo.support is not None and abs(geo.support.z_m - 0.3) < 1e-12
    assert geo.mass_kg > 0


def test_unknown_category_with_mesh_loads_the_mesh(tmp_path):
    mesh = trimesh.creation.cylinder(radius=0.2, height=0.6)
    (tmp_path / "meshes").mkdir()
    mesh.export(tmp_path / "meshes" / "drum.obj")
    data = base_scene()
    box(data).update(category="drum", mesh="meshes/drum.obj")
    (tmp_path / "office.json").write_text(json.dumps(data))
    scene = load_scene(tmp_path / "office.json")
    geo = object_geometry(scene, "box")
    assert np.allclose(geo.size, (0.4, 0.4, 0.6), atol=1e-3)
    assert geo.support is None and abs(geo.footprint_local.area - np.pi * 0.04) < 0.01


def test_mesh_file_missing(tmp_path):
    data = base_scene()
    box(data).update(mesh="meshes/nope.obj")
    (tmp_path / "office.json").write_text(json.dumps(data))
    with pytest.raises(SceneError) as info:
        load_scene(tmp_path / "office.json")
    msg = str(info.value)
    assert "objects[3] ('box')" in msg and "meshes/nope.obj" in msg and "not found" in msg


def test_unreadable_mesh_file(tmp_path):
    (tmp_path / "bad.obj").write_text("# no faces\n")
    data = base_scene()
    box(data).update(mesh="bad.obj")
    with pytest.raises(SceneError) as info:
        parse_scene(data, source_dir=tmp_path, label="office.json")
    assert "objects[3] ('box')" in str(info.value) and "no triangles" in str(info.value)


# --- room and human fields ----------------------------------------------------------------------


def test_room_needs_exactly_one_of_size_and_polygon():
    msg = error_of(lambda d: d["room"].update(polygon=[[0, 0], [6, 0], [6, 5]]))
    assert msg.startswith("scene office.json: room: give exactly one")
    msg = error_of(lambda d: d["room"].pop("size"))
    assert "room: give exactly one" in msg


def test_room_size_and_polygon_values():
    assert "room: size must be two positive" in error_of(lambda d: d["room"].update(size=[0, 5]))
    msg = error_of(lambda d: d.update(room={"polygon": [[0, 0], [6, 5], [6, 0], [0, 5]]}))
    assert "room: polygon must be a simple" in msg
    msg = error_of(lambda d: d.update(room={"polygon": [[0, 0], [6, 0]]}))
    assert "room: polygon must be a list of at least three" in msg


def test_bad_human_position():
    msg = error_of(lambda d: d["human"].update(position=[1.0]))
    assert msg.startswith("scene office.json: human: position must be two finite numbers")


# --- geometry -----------------------------------------------------------------------------------


def test_object_outside_the_room():
    msg = error_of(lambda d: box(d).update(position=[5.9, 3.5, 0.0]))
    assert "objects[3] ('box')" in msg and "sticks out of the room" in msg


def test_object_outside_an_l_shaped_room():
    def ell(d):
        d["room"] = {"polygon": [[0, 0], [6, 0], [6, 5], [3, 5], [3, 3], [0, 3]]}
        box(d)["position"] = [1.5, 3.5, 0.0]  # in the cut-out corner

    msg = error_of(ell)
    assert "objects[3] ('box')" in msg and "sticks out of the room" in msg


def test_touching_the_wall_is_fine():
    data = base_scene()
    box(data).update(position=[0.175, 3.5, 0.0], yaw=0)  # 0.35 wide: left face on x = 0
    check(data)


def test_interpenetrating_objects():
    msg = error_of(lambda d: box(d).update(position=[3.5, 2.5, 0.0], yaw=0))
    assert "objects[0] ('desk')" in msg and "objects[3] ('box')" in msg
    assert "interpenetrate" in msg and "0.75" in msg  # suggests standing it on the desk top


def test_an_object_under_a_table_between_its_legs_is_fine():
    data = base_scene()
    data["objects"][0].update(category="large_table")
    data["objects"][2]["position"] = [3.0, 1.6, 0.0]
    box(data).update(position=[3.0, 2.5, 0.0], yaw=0)
    check(data)


def test_stacked_object_on_a_support_is_fine_and_within_tolerance():
    data = base_scene()
    data["objects"][1]["position"] = [3.0, 2.6, 0.755]  # 5 mm above the desk top
    check(data)


def test_object_floating_in_the_air():
    msg = error_of(lambda d: d["objects"][1].update(position=[3.0, 2.6, 0.9]))
    assert "objects[1] ('monitor')" in msg and "floats" in msg and "0.75" in msg
    msg = error_of(lambda d: box(d).update(position=[1.5, 3.5, 0.5]))
    assert "objects[3] ('box')" in msg and "floats" in msg


def test_object_hanging_off_the_edge_of_its_support_floats():
    msg = error_of(lambda d: d["objects"][1].update(position=[3.8, 2.6, 0.75]))
    assert "objects[1] ('monitor')" in msg and "floats" in msg


def test_object_on_a_chair_seat_must_not_cut_the_backrest():
    data = base_scene()
    box(data).update(position=[3.0, 1.85, 0.46], yaw=0)  # on the seat, clear of the backrest
    check(data)
    msg = error_of(lambda d: box(d).update(position=[3.0, 1.65, 0.46], yaw=0))
    assert "objects[2] ('chair')" in msg and "interpenetrate" in msg


def test_human_outside_the_room():
    msg = error_of(lambda d: d["human"].update(position=[7.0, 1.0]))
    assert msg.startswith("scene office.json: human: start position (7, 1) is outside the room")


def test_human_inside_an_object():
    msg = error_of(lambda d: d["human"].update(position=[3.0, 2.5]))
    assert "human" in msg and "inside objects[0] ('desk')" in msg


def test_human_may_start_on_a_yoga_mat():
    data = base_scene()
    data["human"]["position"] = [5.0, 2.5]
    check(data)


def test_scene_object_lookup():
    scene = check(base_scene())
    assert scene.object("desk").category == "desk"
    with pytest.raises(SceneError, match="no object named 'lamp'.*desk, monitor"):
        scene.object("lamp")


def test_parse_does_not_modify_its_input():
    data = base_scene()
    del data["name"]
    before = copy.deepcopy(data)
    check(data)
    assert data == before
