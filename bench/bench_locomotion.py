"""Benchmark: compute time of procedural locomotion per second of generated motion.

    python bench/bench_locomotion.py [--repeats 5]

Prints, for straight and winding walks of 5, 10 and 20 m (and a 180 deg turn in place), the
motion length, the best wall time of `repeats` runs and seconds of compute per second of motion.
Single-threaded numpy; the first call (caches, imports) is not timed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hoigen.body.skeleton import default_body
from hoigen.conventions import FPS
from hoigen.procedural.locomotion import turn_in_place, walk
from hoigen.procedural.posture import standing_state


def winding(length_m: float) -> np.ndarray:
    """A grid-like A* path of `length_m` with a 90 deg corner every 2.5 m, waypoints 1 m apart."""
    pts, pos, heading = [np.zeros(2)], np.zeros(2), np.array([0.0, 1.0])
    for k in range(int(length_m)):
        if k and k % 3 == 0:
            heading = np.array([heading[1], -heading[0]]) if (k // 3) % 2 else np.array([-heading[1], heading[0]])
        pos = pos + heading
        pts.append(pos)
    return np.array(pts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    body = default_body()
    start = standing_state(body, [0.0, 0.0], 0.0)
    walk(body, start, np.array([[0.0, 0.0], [0.0, 2.0]]))  # warm up
    cases = []
    for length in (5, 10, 20):
        straight = np.stack([np.zeros(length + 1), np.arange(length + 1.0)], 1)
        cases.append((f"walk {length:>2d} m straight", lambda p=straight: walk(body, start, p, rng=0)))
        cases.append((f"walk {length:>2d} m winding", lambda p=winding(length): walk(body, start, p, rng=0)))
    cases.append(("turn in place 180 deg", lambda: turn_in_place(body, start, np.pi)))
    print(f"{'case':<24}{'motion s':>10}{'compute s':>11}{'compute/motion':>16}")
    for name, fn in cases:
        best, clip = np.inf, None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            clip = fn()
            best = min(best, time.perf_counter() - t0)
        motion_s = clip.num_frames / FPS
        print(f"{name:<24}{motion_s:>10.2f}{best:>11.4f}{best / motion_s:>16.5f}")


if __name__ == "__main__":
    main()
