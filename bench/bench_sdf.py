"""Benchmark: scene.mesh.signed_distance on catalog meshes, whole-mesh queries.

    python bench/bench_sdf.py [--points 3000] [--repeats 5]

Prints, per catalog mesh, its triangle count and the best wall time of `repeats` queries of
`points` points (half near the surface, half spread over the bounding box), and the total.
Single-threaded numpy; the first call (imports, mesh build) is not timed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hoigen.scene.catalog import catalog_mesh
from hoigen.scene.mesh import sample_surface, signed_distance

CATEGORIES = ("large_box", "wood_chair", "small_table", "floor_lamp", "clothes_stand")


def query_points(mesh, n: int, seed: int = 0) -> np.ndarray:
    """(n, 3): n/2 surface samples moved up to ~1 cm off the surface, n/2 uniform in the bbox."""
    rng = np.random.default_rng(seed)
    surface, _ = sample_surface(mesh, n // 2, seed=seed)
    lo, hi = mesh.bounds
    spread = lo - 0.1 * (hi - lo) + rng.random((n - n // 2, 3)) * 1.2 * (hi - lo)
    return np.concatenate([surface + rng.normal(scale=0.005, size=surface.shape), spread])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    total = 0.0
    print(f"{'mesh':<14} {'faces':>6} {'ms / ' + str(args.points) + ' pts':>14}")
    for category in CATEGORIES:
        mesh = catalog_mesh(category)
        pts = query_points(mesh, args.points)
        signed_distance(mesh, pts[:10])  # warm up
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            signed_distance(mesh, pts)
            best = min(best, time.perf_counter() - t0)
        total += best
        print(f"{category:<14} {len(mesh.faces):>6} {best * 1e3:>14.1f}")
    print(f"{'total':<14} {'':>6} {total * 1e3:>14.1f}")


if __name__ == "__main__":
    main()
