"""The `track` stage as one callable: train (or resume) the PPO tracker on a run, roll it out, write
tracked.npz and tracking.json; and the evaluation of PPO against the PD-only baseline."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch

from hoigen.conventions import TRACKED_FILE
from hoigen.errors import HoigenError
from hoigen.io.atomic import check_writable, write_text
from hoigen.io.motion import save_motion
from hoigen.physics.constants import PPOConfig

CHECKPOINT_DIR = "tracker"  # inside the run folder
REPORT_FILE = "tracking.json"
POLICIES = ("ppo", "none")


def _env(setup, num_envs: int, device: str, seed: int, threads: int | None):
    from hoigen.physics.env import TrackingEnv

    return TrackingEnv(setup.humanoid, setup.reference, num_envs, device=device, seed=seed, threads=threads)


def _actor_of(alg):
    """The deterministic policy (obs -> actions, on the algorithm's device) of a PPO algorithm."""
    actor = alg.get_policy()

    def act(obs):
        with torch.inference_mode():
            return actor(obs.to(alg.device))

    return act


def track(run_dir: str | os.PathLike, iterations: int = 1000, envs: int | None = None, device: str = "cpu",
          resume: bool = False, policy: str = "ppo", frames: str | None = None, seed: int = 0,
          threads: int | None = None, force: bool = False, cfg: PPOConfig | None = None,
          progress: Callable[[int, int, dict], None] | None = None, time_limit_s: float | None = None,
          select_best: bool = True) -> dict:
    """Track the motion of `run_dir` and write RUN_DIR/tracked.npz and RUN_DIR/tracking.json.

    policy 'ppo' trains for `iterations` (checkpoints in RUN_DIR/tracker; `resume` continues
    them) and rolls the policy out; 'none' rolls out the PD-only baseline. frames 'A:B' tracks a
    clip; time_limit_s stops the training after that many seconds; select_best: roll the policy out
    deterministically before training and every 20 iterations and keep the best (by mean reward). With `resume`, the outputs of the earlier tracking of this run are replaced.
    Returns the report.
    """
    from hoigen.io.rundir import load_run
    from hoigen.physics import ppo, tracker

    if policy not in POLICIES:
        raise HoigenError(f"--policy {policy!r} is not one of {', '.join(POLICIES)}.")
    if iterations < 0 or (envs is not None and envs < 1):
        raise HoigenError("--iterations must be >= 0 and --envs >= 1.")
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    if run.path != run_dir and run_dir.is_file():
        run_dir = run.path
    out_motion, out_report = run_dir / TRACKED_FILE, run_dir / REPORT_FILE
    folder = run_dir / CHECKPOINT_DIR
    if policy == "ppo" and not resume and ppo.checkpoint_exists(folder) and not force:
        raise HoigenError(f"{folder} already holds a tracker checkpoint; pass --resume to continue it or "
                          "--force to start over.")
    replace_outputs = force or resume
    check_writable(out_motion, replace_outputs)
    check_writable(out_report, replace_outputs)
    if resume:
        state = ppo.read_state(folder)
        saved = state.get("frames")
        if frames is None and saved is not None:
            frames = f"{saved[0]}:{saved[1]}"
    cfg = cfg or PPOConfig()
    if resume and state.get("config", {}).get("hidden_dims"):  # the networks the checkpoint holds
        cfg = replace(cfg, hidden_dims=tuple(state["config"]["hidden_dims"]))
    if envs is not None:
        cfg = replace(cfg, num_envs=int(envs))
    if str(device) == "cpu":
        torch.set_num_threads(1)  # the physics threads own the cores; torch's pool would fight them
    setup = tracker.setup(run, frames)
    if resume and list(setup.frames) != list(state.get("frames", setup.frames)):
        raise HoigenError(f"the checkpoint in {folder} tracks frames {state['frames']}, not {list(setup.frames)}; "
                          "leave out --frames or pass --force to start over.")
    extra = {"device": str(device)}
    act = None
    if policy == "ppo":
        torch.manual_seed(seed)  # the networks' initial weights and the action noise
        env = _env(setup, cfg.num_envs, device, seed, threads)

        def on_iteration(done, total, stats):
            if progress is not None:
                progress(done, total, stats)

        score = None
        if select_best:
            def score(alg):  # the mean reward of the deterministic rollout the report is made of
                return tracker.rollout(setup, _actor_of(alg)).mean_reward

        alg, state = ppo.train(env, cfg, iterations, folder, resume=resume, progress=on_iteration,
                               state_extra={"frames": list(setup.frames)}, time_limit_s=time_limit_s,
                               evaluate=score)
        alg.eval_mode()
        act = _actor_of(alg)

        hist = state["history"]
        extra.update({"iterations": state["iteration"], "num_envs": cfg.num_envs,
                      "policy_iteration": state.get("best", {}).get("iteration", state["iteration"]),
                      "final_mean_reward": hist[-1]["mean_reward"] if hist else None,
                      "training_s": sum(h["seconds"] for h in hist)})
    result = tracker.rollout(setup, act)
    rep = tracker.report(setup, result, policy, extra)
    if setup.humanoid.hull_only:
        rep["convex_hulls"] = setup.humanoid.hull_only  # non-convex objects simulated as their hull
    save_motion(out_motion, result.tracked, force=replace_outputs)
    write_text(out_report, json.dumps(rep, indent=1), force=replace_outputs)
    return rep


def evaluate(run_dir: str | os.PathLike, frames: str | None = None) -> list[dict]:
    """Reports of the PD-only baseline and (when RUN_DIR/tracker has a checkpoint) the PPO policy,
    rolled out on the same clip (the checkpoint's clip unless `frames` says otherwise), on CPU."""
    from hoigen.io.rundir import load_run
    from hoigen.physics import ppo, tracker

    run = load_run(run_dir)
    folder = run.path / CHECKPOINT_DIR
    has_policy = ppo.checkpoint_exists(folder)
    if has_policy and frames is None and ppo.read_state(folder).get("frames") is not None:
        a, b = ppo.read_state(folder)["frames"]
        frames = f"{a}:{b}"
    torch.set_num_threads(1)
    setup = tracker.setup(run, frames)
    rows = [tracker.report(setup, tracker.rollout(setup, None), "none")]
    if has_policy:
        act = ppo.policy_from_checkpoint(folder, _env(setup, 1, "cpu", 0, 1))
        state = ppo.read_state(folder)
        best = state.get("best", {}).get("iteration")
        rows.append(tracker.report(setup, tracker.rollout(setup, act), "ppo",
                                   {"iterations": state["iteration"],
                                    "policy_iteration": state["iteration"] if best is None else best}))
    return rows
