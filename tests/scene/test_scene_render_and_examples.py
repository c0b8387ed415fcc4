"""Pictures, CLI tables, and the example scenes a new user runs first."""

from pathlib import Path

import matplotlib.image
import pytest
from rich.console import Console
from shapely.geometry import Point
from shapely.ops import unary_union

from hoigen.errors import OutputExistsError
from hoigen.scene import CATEGORIES, load_scene, object_geometry, resting_on
from hoigen.scene.check import catalog_table, scene_table
from hoigen.scene.render import IMAGE_SIZE_PX, draw_layout, draw_path, draw_scene

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCENES = ["office", "living_room", "dining_room"]
PERSON_RADIUS_M = 0.4  # walking needs a 0.8 m corridor
REACH_M = 0.35  # a person stands within this of what they pick up


@pytest.fixture(scope="module")
def office():
    return load_scene(EXAMPLES / "office.json")


def test_draw_scene_writes_a_png_of_the_expected_size_and_never_overwrites(office, tmp_path):
    out = tmp_path / "office.png"
    draw_scene(office, out)
    assert out.stat().st_size > 10_000
    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (IMAGE_SIZE_PX[1], IMAGE_SIZE_PX[0])
    assert image[..., :3].std() > 0.05  # not a blank canvas
    before = out.read_bytes()
    with pytest.raises(OutputExistsError):
        draw_scene(office, out, title="again")
    assert out.read_bytes() == before
    draw_scene(office, out, force=True, title="forced")
    assert out.read_bytes() != before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left


def test_draw_scene_takes_extra_layers_for_targets_and_paths(office, tmp_path):
    targets = {"moving_box": (2.5, 2.5, 0.0, 90.0), "chair": (3.0, 3.0, 0.0, 45.0)}

    def extra(ax):
        draw_layout(ax, office, poses=targets, alpha=0.4, only=list(targets), linestyle="--")
        draw_path(ax, [[0.8, 0.8], [2.0, 1.5], [2.5, 2.5]], color="purple", label="carry path")
        return []

    out = draw_scene(office, tmp_path / "plan.png", extra=extra)
    assert matplotlib.image.imread(out).shape[:2] == (IMAGE_SIZE_PX[1], IMAGE_SIZE_PX[0])


def _text(table) -> str:
    console = Console(width=200, record=True)
    console.print(table)
    return console.export_text()


def test_scene_table_lists_every_object_with_its_support(office):
    table = scene_table(office)
    assert table.row_count == len(office.objects)
    text = _text(table)
    assert "monitor" in text and "desk" in text and "floor" in text and "1.20×0.60×0.75" in text


def test_catalog_table_lists_every_category():
    table = catalog_table()
    assert table.row_count == len(CATEGORIES)
    text = _text(table)
    assert all(name in text for name in CATEGORIES) and "0.006" in text


@pytest.mark.parametrize("name", SCENES)
def test_example_scene_is_plausible(name):
    scene = load_scene(EXAMPLES / f"{name}.json")
    assert 4 <= len(scene.objects) <= 8
    xmin, ymin, xmax, ymax = scene.room.outline().bounds
    assert 5.0 <= xmax - xmin <= 7.0 and 4.0 <= ymax - ymin <= 6.0
    on = resting_on(scene)
    assert any(v is not None for v in on.values()), "something starts stacked"
    assert any(o.static for o in scene.objects) and any(not o.static for o in scene.objects)
    for obj in scene.objects:
        if on[obj.name] is not None:
            geo = object_geometry(scene, on[obj.name])
            support = scene.object(on[obj.name])
            assert abs(obj.position[2] - support.position[2] - geo.support.z_m) < 1e-9


@pytest.mark.parametrize("name", SCENES)
def test_example_scene_leaves_corridors_to_every_movable_object(name):
    """Free floor for a 0.8 m wide person, connected from the start to every movable object."""
    scene = load_scene(EXAMPLES / f"{name}.json")
    blocked = unary_union([
        object_geometry(scene, o).footprint(o.position, o.yaw_rad).buffer(PERSON_RADIUS_M)
        for o in scene.objects if o.position[2] + object_geometry(scene, o).height > 0.03])
    free = scene.room.outline().buffer(-PERSON_RADIUS_M).difference(blocked)
    start = Point(scene.human.position)
    parts = list(getattr(free, "geoms", [free]))
    reachable = [p for p in parts if p.buffer(1e-6).contains(start)]
    assert reachable, "the human starts on free floor"
    region = reachable[0]
    on = resting_on(scene)
    for obj in scene.objects:
        if obj.static:
            continue
        base = obj
        while on[base.name] is not None:
            base = scene.object(on[base.name])  # reach a stacked object from its support
        fp = object_geometry(scene, base).footprint(base.position, base.yaw_rad)
        assert fp.buffer(PERSON_RADIUS_M + REACH_M).intersects(region), obj.name
    assert region.area > 0.3 * scene.room.outline().area
