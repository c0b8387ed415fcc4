"""Benchmark: plan-driven procedural synthesis time per second of motion, and corpus throughput.

    python bench/bench_synthesis.py [--repeats 3] [--sequences 24] [--workers 2]

Prints, for one interaction per object kind (walk up, grasp, lift, carry 3 m, put down, step
away) and for a two-step plan, the motion length, the best wall time of `repeats` runs and the
seconds of compute per second of motion; then the corpus generator's sequences per second and
motion minutes per wall minute with `workers` processes. The first call (imports, caches) is
not timed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from hoigen.body.skeleton import default_body
from hoigen.conventions import FPS
from hoigen.procedural.posture import standing_state
from hoigen.procedural.sequence import ObjectInfo, interaction_sequence
from hoigen.scene.catalog import CATEGORIES, catalog_mesh, support_top

KINDS = ("large_box", "small_box", "wood_chair", "large_table", "monitor", "floor_lamp", "clothes_stand")

PLAN_SCENE = {
    "name": "bench", "room": {"size": [6.0, 5.0]}, "human": {"position": [0.8, 0.8], "yaw": 0},
    "objects": [
        {"name": "table", "category": "small_table", "position": [4.5, 3.5, 0.0]},
        {"name": "box", "category": "small_box", "position": [1.5, 3.5, 0.0]},
        {"name": "chair", "category": "wood_chair", "position": [4.5, 1.0, 0.0], "yaw": 90},
    ],
}
PLAN = {
    "instruction": "bench", "scene": "bench", "relations": [], "scene_map": [],
    "llm": {"backend": "offline", "model": None, "attempts": 1},
    "steps": [
        {"object": "box", "action": "lift the box, move the box, put down the box",
         "start": {"position": [1.5, 3.5, 0.0], "yaw": 0.0}, "goal": {"position": [4.5, 3.5, 0.5], "yaw": 90.0},
         "approach_path": [[0.8, 0.8], [1.1, 1.8], [1.4, 2.7]],
         "carry_path": [[1.5, 3.5], [2.5, 3.5], [3.5, 3.5], [4.5, 3.5]]},
        {"object": "chair", "action": "lift the chair, move the chair, put down the chair",
         "start": {"position": [4.5, 1.0, 0.0], "yaw": 90.0}, "goal": {"position": [2.5, 2.0, 0.0], "yaw": 0.0},
         "approach_path": [[3.9, 2.6], [3.7, 1.9], [3.7, 1.0]],
         "carry_path": [[4.5, 1.0], [3.5, 1.5], [2.5, 2.0]]},
    ],
}


def time_interactions(body, repeats: int) -> None:
    print(f"{'interaction':16s} {'motion s':>9s} {'wall s':>8s} {'s per s':>8s}")
    total_motion = total_wall = 0.0
    for cat in KINDS:
        size = np.array(CATEGORIES[cat].default_size)
        top = support_top(cat)
        info = ObjectInfo(cat, cat, size, catalog_mesh(cat), None if top is None else top.height_m)
        start = standing_state(body, [-2.0, 0.0], 0.0)
        best, frames = np.inf, 0
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = interaction_sequence(body, start, info, np.zeros(3), 0.0, np.array([3.0, 0.5, 0.0]), 1.2,
                                       rng=np.random.default_rng(0))
            best = min(best, time.perf_counter() - t0)
            frames = res.clip.num_frames
        motion_s = frames / FPS
        total_motion += motion_s
        total_wall += best
        print(f"{cat:16s} {motion_s:9.1f} {best:8.2f} {best / motion_s:8.3f}")
    print(f"{'all kinds':16s} {total_motion:9.1f} {total_wall:8.2f} {total_wall / total_motion:8.3f}")


def time_plan(repeats: int) -> None:
    from hoigen.io.motion import load_motion
    from hoigen.synthesis import synthesize

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "scene.json").write_text(json.dumps(PLAN_SCENE))
        (d / "plan.json").write_text(json.dumps(PLAN))
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            path = synthesize(d, force=True)
            best = min(best, time.perf_counter() - t0)
        m = load_motion(path)
        print(f"{'2-step plan':16s} {m.duration_s:9.1f} {best:8.2f} {best / m.duration_s:8.3f}  (synthesize(), file written)")


def time_corpus(sequences: int, workers: int) -> None:
    from hoigen.data.synth import synth_corpus

    d = Path(tempfile.mkdtemp())
    try:
        t0 = time.perf_counter()
        index = json.loads(synth_corpus(d, sequences, seed=0, workers=workers).read_text())
        wall = time.perf_counter() - t0
        motion_s = sum(e["duration_s"] for e in index["sequences"] if e["kind"] in ("interaction", "locomotion"))
        print(f"corpus: {sequences} sequences ({len(index['sequences'])} files) with {workers} worker(s) in "
              f"{wall:.1f} s: {sequences / wall:.2f} sequences/s, {motion_s / 60:.1f} min of motion, "
              f"{motion_s / wall:.1f} s of motion per wall second")
    finally:
        shutil.rmtree(d, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sequences", type=int, default=24)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    body = default_body()
    start = standing_state(body, [-2.0, 0.0], 0.0)
    size = np.array(CATEGORIES["large_box"].default_size)
    interaction_sequence(body, start, ObjectInfo("w", "large_box", size, catalog_mesh("large_box")), np.zeros(3), 0.0,
                         np.array([2.0, 0.0, 0.0]), 0.0)  # warm up
    time_interactions(body, args.repeats)
    time_plan(args.repeats)
    time_corpus(args.sequences, args.workers)


if __name__ == "__main__":
    main()
