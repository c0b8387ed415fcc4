"""The solver's view of each object is kept on the object's geometry, so nothing outlives the
scene it came from (a module-level cache used to keep every geometry of every scene alive)."""

import gc
import weakref
from pathlib import Path

from hoigen.planner.solver import scene_bodies
from hoigen.scene import load_scene, object_geometry

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_solver_bodies_live_and_die_with_their_scene():
    scene = load_scene(EXAMPLES / "office.json")
    bodies = scene_bodies(scene)
    assert scene_bodies(scene)["desk"] is bodies["desk"]  # kept, not rebuilt
    refs = [weakref.ref(object_geometry(scene, o.name)) for o in scene.objects]
    del scene, bodies
    gc.collect()
    assert all(r() is None for r in refs)
