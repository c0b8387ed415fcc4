"""Benchmark: the grasp optimizer on every catalog object the corpus grasps.

    python bench/bench_grasp.py [--grasps 3] [--iterations 200] [--candidates 12] [--device cpu]

For each category of `data.synth.CORPUS_CATEGORIES` at its default size, optimizes `grasps`
grasps (approached from the front, left, back and right in turn, seeds 0, 1, ...) starting
from the rule provider's wrists, and prints the share that passes the success thresholds
(every contact within 5 mm of the surface, penetration under 2 mm), the mean |contact distance|,
the worst penetration, and the mean wall time and CPU time per grasp (the provider's whole call:
the rule start, the optimizer with OptimizerConfig.threads CPU threads, the exact checks). On a
shared machine the wall time includes waiting for a core; the CPU time does not.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from hoigen.body.skeleton import default_body
from hoigen.data.synth import CORPUS_CATEGORIES
from hoigen.grasp import GraspRequest
from hoigen.grasp.optimizer import GraspWarning, OptimizedGraspProvider, OptimizerConfig
from hoigen.scene.catalog import CATEGORIES, catalog_mesh
from hoigen.scene.mesh import MeshSDF

APPROACHES = ((0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 0.0))  # from the front, left, back, right


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", type=int, default=3, help="grasps per category")
    parser.add_argument("--iterations", type=int, default=OptimizerConfig.iterations)
    parser.add_argument("--candidates", type=int, default=OptimizerConfig.candidates)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--categories", nargs="*", default=list(CORPUS_CATEGORIES))
    args = parser.parse_args()
    body = default_body()
    config = OptimizerConfig(iterations=args.iterations, candidates=args.candidates)
    print(f"{args.grasps} grasps per object, {args.iterations} iterations x {args.candidates} candidates, "
          f"{args.device}")
    print(f"{'object':<14}{'style':>9}{'success':>9}{'mean contact mm':>17}{'max pen mm':>12}{'wall s':>10}{'CPU s':>10}")
    totals = []
    for cat in args.categories:
        size = np.array(CATEGORIES[cat].default_size)
        mesh = catalog_mesh(cat, size)
        sdf = MeshSDF(mesh)
        results, walls, cpus = [], [], []
        for k in range(args.grasps):
            request = GraspRequest(mesh, size, cat, np.array(APPROACHES[k % len(APPROACHES)]), sdf=sdf)
            provider = OptimizedGraspProvider(config, seed=k, device=args.device)
            t0, c0 = time.perf_counter(), time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", GraspWarning)  # counted below as a failure
                results.append(provider.optimize(body, request))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        ok = sum(r.passed for r in results)
        totals += [(r.passed, w, c) for r, w, c in zip(results, walls, cpus)]
        print(f"{cat:<14}{results[0].grasp.style:>9}{ok:>5}/{len(results):<3}"
              f"{np.mean([r.mean_contact_m for r in results]) * 1000:>17.2f}"
              f"{max(r.penetration_m for r in results) * 1000:>12.2f}{np.mean(walls):>10.1f}{np.mean(cpus):>10.1f}",
              flush=True)
    passed = sum(t[0] for t in totals)
    print(f"{'all':<14}{'':>9}{passed:>5}/{len(totals):<3}{'':>29}{np.mean([t[1] for t in totals]):>10.1f}"
          f"{np.mean([t[2] for t in totals]):>10.1f}")


if __name__ == "__main__":
    main()
