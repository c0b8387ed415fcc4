"""Benchmark: instruction -> motion.npz with both generators side by side (issue 14).

    python bench/bench_run.py [--scene examples/office.json]
        [--instruction "put the monitor on the desk and the chair in front of the desk"]
        [--threads 2] [--stages full] [--out DIR] [--json FILE]

Plans the instruction once (offline planner), then synthesizes it with the procedural and the
diffusion generator and prints the wall time of each stage and in total: for the diffusion
generator the model loading, the navigation model, the script (with the text encoder's first
load), CoarseNet, the grasp optimizer, RefineNet, post-processing and FingerNet, summed over the
plan's steps; plus whether each motion meets `hoigen eval motion`'s quality bounds. --out keeps
the two run folders (plan, scene, motion-procedural / motion-diffusion as motion.npz each).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="examples/office.json")
    ap.add_argument("--instruction", default="put the monitor on the desk and the chair in front of the desk")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--stages", default="full")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="keep the run folders here")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from hoigen.body.smplx_body import load_body
    from hoigen.io.motion import save_motion
    from hoigen.io.plan import load_plan
    from hoigen.metrics.checks import motion_checks
    from hoigen.planner.pipeline import plan_scene
    from hoigen.scene import load_scene
    from hoigen.synthesis import generate

    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_run_"))
    plan_dir = root / "plan"
    t0 = time.perf_counter()
    plan_scene(args.scene, args.instruction, llm="offline", out_dir=plan_dir, baseline=False, seed=args.seed, force=True)
    plan_s = time.perf_counter() - t0
    plan = load_plan(plan_dir / "plan.json")
    scene = load_scene(plan_dir / "scene.json")
    body = load_body()
    rows = {}
    for name, options in (("procedural", {}), ("diffusion", {"stages": args.stages})):
        t0 = time.perf_counter()
        motion, timings = generate(plan, scene, body, seed=args.seed, generator=name, options=options)
        total = time.perf_counter() - t0
        run = root / name
        run.mkdir(parents=True, exist_ok=True)
        for f in ("plan.json", "scene.json"):
            shutil.copy(plan_dir / f, run / f)
        motion.meta.update({"generator": name, "scene_path": "scene.json", "seed": args.seed})
        save_motion(run / "motion.npz", motion, force=True)
        checks = motion_checks(run)
        stage_s = dict(motion.meta.get("stage_seconds", {}))
        if stage_s:
            stage_s = {"load models": round(total - sum(timings["steps_s"]), 3), **stage_s}
        rows[name] = {"total_s": round(total, 2), "steps_s": timings["steps_s"], "stages_s": stage_s,
                      "frames": motion.num_frames, "duration_s": round(motion.duration_s, 1),
                      "quality_failing": checks.failing("quality"), "naturalness_failing": checks.failing("naturalness")}
    print(f"{args.instruction!r} in {args.scene} (plan {plan_s:.1f} s, {len(plan.steps)} steps, "
          f"{torch.get_num_threads()} threads)")
    print(f"{'':24s}{'procedural':>14s}{'diffusion':>14s}")
    p, d = rows["procedural"], rows["diffusion"]
    print(f"{'motion':24s}{p['duration_s']:>13.1f}s{d['duration_s']:>13.1f}s")
    for k, v in d["stages_s"].items():
        print(f"{k:24s}{'':>14s}{v:>13.1f}s")
    print(f"{'total (synthesis)':24s}{p['total_s']:>13.1f}s{d['total_s']:>13.1f}s")
    for k in ("quality_failing", "naturalness_failing"):
        print(f"{k.replace('_failing', ' bounds met'):24s}"
              + "".join(f"{('yes' if not r[k] else 'no: ' + ', '.join(r[k]))[:13]:>14s}" for r in (p, d)))
    if args.json:
        Path(args.json).write_text(json.dumps({"plan_s": round(plan_s, 2), **rows}, indent=1) + "\n")
    if not args.out:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
