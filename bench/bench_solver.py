"""Planner speed on one core: the scene-map solver on a synthetic 50-object room (20 x 20 m, chains
of on / adjacent / facing), the layout check, and A* across a 10 x 10 m room at 5 cm.

Prints figures; asserts nothing. Target: solver < 1 s.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hoigen.planner.paths import astar, build_grid, carry_path  # noqa: E402
from hoigen.planner.relations import RelationProgram  # noqa: E402
from hoigen.planner.solver import layout_errors, solve_scene_map, start_poses  # noqa: E402
from hoigen.scene import load_scene  # noqa: E402

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is not needed here
    pass


def synthetic_scene(folder: Path):
    """10 groups of 5 (desk, monitor, chair, lamp, box) on a 20 x 20 m floor, plus relations:
    each group's monitor on its desk facing its chair, chair south of the desk facing it, lamp
    east of the desk, box west of the lamp's neighbour desk (a chain across groups)."""
    objects, relations, plan = [], [], []
    rng = np.random.default_rng(0)
    for g in range(10):
        gx, gy = 2.5 + 4.0 * (g % 5), 4.0 + 8.0 * (g // 5)
        objects += [
            {"name": f"desk{g}", "category": "desk", "position": [gx, gy, 0], "yaw": 0},
            {"name": f"monitor{g}", "category": "monitor", "position": [gx + 1.2, gy + 2.5, 0],
             "yaw": float(rng.uniform(-180, 180))},
            {"name": f"chair{g}", "category": "wood_chair", "position": [gx - 1.0, gy + 2.5, 0], "yaw": 90},
            {"name": f"lamp{g}", "category": "floor_lamp", "position": [gx, gy + 2.2, 0], "yaw": 0},
            {"name": f"box{g}", "category": "small_box", "position": [gx + 1.2, gy - 2.0, 0], "yaw": 0},
        ]
        relations += [
            {"relation": "on", "object": f"monitor{g}", "reference": f"desk{g}"},
            {"relation": "facing", "object": f"monitor{g}", "reference": f"chair{g}"},
            {"relation": "adjacent", "object": f"chair{g}", "reference": f"desk{g}", "direction": "south",
             "distance": 0.2},
            {"relation": "facing", "object": f"chair{g}", "reference": f"desk{g}"},
            {"relation": "adjacent", "object": f"lamp{g}", "reference": f"desk{g}", "direction": "east",
             "distance": 0.1},
            {"relation": "adjacent", "object": f"box{g}", "reference": f"lamp{g}", "direction": "south",
             "distance": 0.3},
        ]
        plan += [{"object": n, "action": f"lift the {n}, move the {n}, put down the {n}"}
                 for n in (f"monitor{g}", f"chair{g}", f"lamp{g}", f"box{g}")]
    scene_file = folder / "bench50.json"
    scene_file.write_text(json.dumps({
        "name": "bench50", "room": {"size": [20.0, 20.0]}, "human": {"position": [0.5, 0.5], "yaw": 0},
        "objects": objects,
    }))
    program = RelationProgram.model_validate({"reasoning": "", "relations": relations, "plan": plan})
    return load_scene(scene_file), program


def timed(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        scene, program = synthetic_scene(Path(tmp))
        solve_scene_map(scene, program)  # warm the geometry caches (mesh building is not solving)
        t_solve, smap = timed(lambda: solve_scene_map(scene, program), 5)
        t_check, errors = timed(lambda: layout_errors(scene, smap.poses, program.relations), 1)
        print(f"solver, 50 objects / {len(program.relations)} relations: {t_solve * 1000:.0f} ms "
              f"(median of 5; target < 1000 ms); {len(smap.moved())} moved")
        print(f"layout check on real meshes: {t_check * 1000:.0f} ms, {len(errors)} problems")

        small = json.loads((Path(tmp) / "bench50.json").read_text())
        small.update(room={"size": [10.0, 10.0]}, objects=[
            {"name": "wall", "category": "box", "size": [0.3, 8.0, 1.0], "position": [5.0, 4.0, 0.0],
             "static": True}])
        (Path(tmp) / "room10.json").write_text(json.dumps(small))
        room = load_scene(Path(tmp) / "room10.json")
        t_grid, grid = timed(lambda: build_grid(room, start_poses(room), clearance_m=0.3), 5)
        start, goal = grid.cell((1.0, 1.0)), grid.cell((9.0, 1.0))
        t_astar, cells = timed(lambda: astar(grid.blocked, start, goal=goal), 5)
        t_path, path = timed(lambda: carry_path(grid, (1.0, 1.0), (9.0, 1.0), 0.5), 5)
        blocked = np.zeros((200, 200), dtype=bool)
        t_open, _ = timed(lambda: astar(blocked, (0, 0), goal=(199, 199)), 5)
        print(f"10 x 10 m room at 5 cm ({grid.shape[1]} x {grid.shape[0]} cells): grid {t_grid * 1000:.1f} ms, "
              f"A* around a wall {t_astar * 1000:.0f} ms ({len(cells)} cells), "
              f"with shortcut + resampling {t_path * 1000:.0f} ms ({len(path)} waypoints), "
              f"A* corner to corner in the open {t_open * 1000:.0f} ms")


if __name__ == "__main__":
    main()
