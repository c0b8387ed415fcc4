"""Rollouts to tracked.npz, clips, the report, and the `hoigen track` / `eval tracking` commands
as a user runs them (exit codes, one-sentence errors, files written)."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from hoigen.io.motion import load_motion
from hoigen.io.rundir import reference_clip
from hoigen.physics.tracker import falls, motion_from_qpos, parse_frames, slice_motion

from .conftest import FIRST_CONTACT, FRAMES

RECONSTRUCT_TOLERANCE_M = 1e-4


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def hoigen(capsys, monkeypatch):
    """Run the `hoigen` command in this process (the imports of torch / MuJoCo / rsl_rl dominate a
    subprocess's time) exactly as `main()` runs it: exit code, stdout, stderr."""
    from hoigen.cli import main

    def run(*args: str) -> Result:
        monkeypatch.setattr(sys, "argv", ["hoigen", *args])
        capsys.readouterr()
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exc.code or 0
        out = capsys.readouterr()
        return Result(int(code), out.out, out.err)

    return run


def test_reference_states_turn_back_into_the_reference_motion(tracking_setup):
    from hoigen.physics.env import TrackingEnv

    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 1, threads=1)
    frames = torch.arange(FRAMES)
    qpos, _ = env.reference_state(frames)
    motion = motion_from_qpos(tracking_setup, qpos.double().numpy(), np.zeros((FRAMES, 4)))
    assert np.abs(motion.joints - tracking_setup.motion.joints).max() < RECONSTRUCT_TOLERANCE_M
    assert np.abs(motion.object_trans - tracking_setup.motion.object_trans).max() < 1e-5


def test_clip_shifts_segments_and_phases(tracking_setup):
    clip = slice_motion(tracking_setup.motion, 5, 20)
    assert clip.num_frames == 15 and clip.meta["clip_frames"] == [5, 20]
    seg = clip.segments[0]
    assert seg["frames"] == [0, 15]
    assert seg["contact_phases"]["left"] == {"pre_contact": [0, FIRST_CONTACT - 5], "contact": [FIRST_CONTACT - 5, 15]}
    assert parse_frames(None, 30) == (0, 30) and parse_frames("5:", 30) == (5, 30)


def test_falls_count_episodes_of_fallen_frames():
    assert falls(np.array([0, 0, 1, 1, 0, 1, 0], bool)) == 2
    assert falls(np.array([1, 1, 0], bool)) == 1
    assert falls(np.zeros(4, bool)) == 0


def test_pd_only_track_writes_a_valid_tracked_motion(run_dir, hoigen):
    res = hoigen("track", str(run_dir), "--policy", "none", "--threads", "1", "--frames", "5:")
    assert res.returncode == 0, res.stderr
    tracked = load_motion(run_dir / "tracked.npz")
    reference = load_motion(run_dir / "motion.npz")
    assert tracked.num_frames == FRAMES - 5 and tracked.object_names == ["box"]
    clip = reference_clip(reference, tracked)  # what render and view show beside it
    assert np.array_equal(clip.joints, reference.joints[5:])
    report = json.loads((run_dir / "tracking.json").read_text())
    assert report["policy"] == "none" and report["falls"] == 0  # standing still under PD
    assert report["E_h_cm"] < 5.0 and report["objects"]["box"]["goal_reached"]
    assert tracked.contacts[1:, 2:].min() == 1  # both feet on the floor all along (after settling)
    # the same again would overwrite: refused without --force, one sentence, exit 2
    res = hoigen("track", str(run_dir), "--policy", "none")
    assert res.returncode == 2 and "--force" in res.stderr and "Traceback" not in res.stderr
    # a tracked run renders side by side with its reference
    res = hoigen("render", str(run_dir), "--tracked", "--side-by-side", "-o", str(run_dir / "sbs.mp4"),
                 "--size", "128x64", "--fps", "5")
    assert res.returncode == 0, res.stderr
    import imageio.v2 as imageio

    frame = imageio.get_reader(str(run_dir / "sbs.mp4")).get_data(0)
    assert frame.shape == (64, 128, 3)


def test_bad_input_is_one_sentence_and_exit_2(run_dir, hoigen):
    res = hoigen("track", str(run_dir), "--frames", "20:10", "--policy", "none")
    assert res.returncode == 2 and "--frames" in res.stderr and "Traceback" not in res.stderr
    res = hoigen("track", str(run_dir), "--device", "cuda", "--envs", "2", "--iterations", "1")
    assert res.returncode == 2 and "pip install mujoco-warp" in res.stderr and "Traceback" not in res.stderr
    assert not (run_dir / "tracked.npz").exists()  # nothing half-written
    res = hoigen("track", str(run_dir), "--resume", "--iterations", "1")
    assert res.returncode == 2 and "no tracker checkpoint" in res.stderr
    res = hoigen("track", str(run_dir), "--hidden", "64,x", "--iterations", "1")
    assert res.returncode == 2 and "--hidden" in res.stderr and "Traceback" not in res.stderr


def test_train_then_eval_prints_both_rows(run_dir, hoigen):
    res = hoigen("track", str(run_dir), "--envs", "2", "--iterations", "2", "--threads", "1")
    assert res.returncode == 0, res.stderr
    assert (run_dir / "tracker" / "policy.safetensors").is_file()
    res = hoigen("eval", "tracking", str(run_dir), "--json")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r["policy"] for r in rows] == ["none", "ppo"] and rows[1]["iterations"] == 2
    assert rows[1]["policy_iteration"] in (0, 1, 2)  # the best-evaluated policy is the one rolled out
    res = hoigen("track", str(run_dir), "--envs", "2", "--iterations", "1")
    assert res.returncode == 2 and "--resume" in res.stderr
