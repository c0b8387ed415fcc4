"""Benchmark: the physics tracker's throughput on the standing-in-front-of-a-box reference.

    python bench/bench_physics.py [--envs 1 16 64] [--steps 30] [--threads N] [--ppo-envs 16]

Prints, per environment count, simulated physics steps per second (120 Hz steps, all
environments together) and control steps per second of the full TrackingEnv.step (observation
and reward included), on CPU and, when mujoco-warp and a CUDA GPU are present, on the GPU; then
the wall time of one PPO iteration (collection of envs x 8 steps + update, the paper's networks).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hoigen.body.skeleton import default_body
from hoigen.io.motion import motion_from_params, save_motion
from hoigen.io.rundir import load_run
from hoigen.physics.constants import SUBSTEPS, PPOConfig
from hoigen.physics.env import TrackingEnv
from hoigen.physics.ppo import make_algorithm, train
from hoigen.physics.tracker import setup

FRAMES = 60


def standing_run(folder: Path) -> Path:
    body = default_body()
    pose = body.standing_pose((1.5, 1.0), 0.0)

    def rep(x):
        return np.repeat(x.detach().numpy()[None].astype(float), FRAMES, 0)

    motion = motion_from_params(body, rep(pose.trans), rep(pose.root_orient), rep(pose.pose_body),
                                rep(pose.pose_hand), object_names=["box"],
                                object_trans=np.repeat(np.array([[[1.5, 1.6, 0.0]]]), FRAMES, 1),
                                segments=[{"kind": "interaction", "frames": [0, FRAMES], "object": "box",
                                           "contact_phases": {"left": {"pre_contact": [0, 20]}}}],
                                meta={"body": {"name": "default", "proportions": body.proportions}})
    scene = {"name": "bench", "room": {"size": [3.0, 3.0]}, "human": {"position": [1.5, 1.0], "yaw": 0},
             "objects": [{"name": "box", "category": "small_box", "position": [1.5, 1.6, 0.0]}]}
    (folder / "scene.json").write_text(json.dumps(scene))
    save_motion(folder / "motion.npz", motion)
    return folder


def devices() -> list[str]:
    out = ["cpu"]
    try:
        import mujoco_warp  # noqa: F401
    except ImportError:
        return out
    if torch.cuda.is_available():
        out.append("cuda")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--steps", type=int, default=30, help="control steps timed per setting")
    parser.add_argument("--threads", type=int, default=None, help="CPU simulation threads (default: all cores)")
    parser.add_argument("--ppo-envs", type=int, default=16)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        s = setup(load_run(standing_run(Path(tmp))))
        for device in devices():
            print(f"{device}: {'envs':>5} {'sim steps/s':>12} {'env steps/s':>12}")
            for n in args.envs:
                env = TrackingEnv(s.humanoid, s.reference, n, device=device, threads=args.threads)
                zeros = torch.zeros(n, env.num_actions, device=env.device)
                env.step(zeros)  # warm up (threads, kernels)
                t0 = time.perf_counter()
                for _ in range(args.steps):
                    env.backend.step(env.targets(zeros), SUBSTEPS)
                sim = time.perf_counter() - t0
                t0 = time.perf_counter()
                for _ in range(args.steps):
                    env.step(zeros)
                full = time.perf_counter() - t0
                print(f"{'':5} {n:>5} {n * args.steps * SUBSTEPS / sim:>12.0f} {n * args.steps / full:>12.0f}")
            env = TrackingEnv(s.humanoid, s.reference, args.ppo_envs, device=device, threads=args.threads)
            cfg = PPOConfig(num_envs=args.ppo_envs)
            make_algorithm(env, cfg)
            _, state = train(env, cfg, 3, Path(tmp) / f"ppo_{device}")
            per_it = min(h["seconds"] for h in state["history"])
            print(f"{device}: PPO iteration ({args.ppo_envs} envs x {cfg.steps_per_env} steps, "
                  f"networks {cfg.hidden_dims}): {per_it:.2f} s")


if __name__ == "__main__":
    main()
