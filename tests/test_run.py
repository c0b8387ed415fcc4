"""`hoigen run` end to end on a small room: every stage's files, resume, --force, --no-render."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

SCENE = {
    "name": "small_room",
    "room": {"size": [4.0, 3.0]},
    "human": {"position": [0.8, 0.8], "yaw": 0},
    "objects": [
        {"name": "shelf", "category": "shelf", "position": [3.3, 2.7, 0.0], "yaw": 180, "static": True},
        {"name": "box", "category": "small_box", "position": [1.8, 1.2, 0.0], "yaw": 0},
    ],
}
PROGRAM = {
    "reasoning": "The box goes beside the shelf.",
    "relations": [{"relation": "adjacent", "object": "box", "reference": "shelf",
                   "direction": "west", "distance": 0.3}],
    "plan": [{"object": "box", "action": "lift the box, move the box, put down the box"}],
}


def _inputs(tmp_path: Path) -> tuple[Path, Path]:
    scene = tmp_path / "room.json"
    scene.write_text(json.dumps(SCENE))
    program = tmp_path / "program.json"
    program.write_text(json.dumps(PROGRAM))
    return scene, program


def test_run_writes_every_stage_and_resumes(tmp_path):
    from hoigen.io.motion import load_motion
    from hoigen.run import run_pipeline

    scene, program = _inputs(tmp_path)
    out = tmp_path / "run"
    result = run_pipeline(scene, "put the box next to the shelf", out, llm=f"replay:{program}",
                          video_size=(320, 180))
    assert [s.name for s in result.stages] == ["plan", "synthesize", "export", "render"]
    assert not any(s.skipped for s in result.stages)
    for name in ("plan.json", "plan.png", "scene.json", "motion.npz", "motion.glb", "preview.mp4", "run.json"):
        assert (out / name).stat().st_size > 0, name
    motion = load_motion(out / "motion.npz")
    goal = json.loads((out / "plan.json").read_text())["steps"][0]["goal"]["position"]
    k = list(motion.object_names).index("box")
    assert np.linalg.norm(motion.object_trans[k, -1, :2] - np.array(goal[:2])) < 0.05

    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    again = run_pipeline(scene, "put the box next to the shelf", out, llm=f"replay:{program}",
                         video_size=(320, 180))
    assert all(s.skipped for s in again.stages)
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.name != "run.json"} == {
        k: v for k, v in stamps.items() if k != "run.json"}

    # A changed input redoes that stage and everything after it.
    redo = run_pipeline(scene, "put the box next to the shelf", out, llm=f"replay:{program}",
                        seed=1, render=False)
    assert [(s.name, s.skipped) for s in redo.stages] == [("plan", False), ("synthesize", False)]


def test_run_cli_bad_scene_writes_nothing(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x", "room": {"size": [3, 3]}')
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "hoigen.cli", "run", "--scene", str(bad),
                          "--instruction", "tidy up", "--out", str(out), "--no-render"],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "JSON" in res.stderr
    assert not out.exists() or not any(out.iterdir())


def test_eval_motion_passes_a_good_run_and_flags_sliding_feet(tmp_path):
    from hoigen.io.motion import load_motion, save_motion
    from hoigen.run import run_pipeline

    scene, program = _inputs(tmp_path)
    out = tmp_path / "run"
    run_pipeline(scene, "put the box next to the shelf", out, llm=f"replay:{program}", render=False)
    # The quality bounds decide this test's exit codes (the naturalness bounds of issue 9 are
    # tested in tests/metrics/test_naturalness.py); the subprocess runs this checkout's code.
    cmd = [sys.executable, "-m", "hoigen.cli", "eval", "motion", str(out), "--bounds", "quality"]
    env = {"COLUMNS": "200", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "foot_slide_m_per_contact_frame" in res.stdout

    # Drag the whole body 2 cm per frame while the feet are labelled planted: sliding feet.
    motion = load_motion(out / "motion.npz")
    motion.trans = motion.trans + np.arange(motion.num_frames)[:, None] * np.array([0.02, 0.0, 0.0])
    motion.joints = motion.joints + np.arange(motion.num_frames)[:, None, None] * np.array([0.02, 0.0, 0.0])
    save_motion(out / "motion.npz", motion, force=True)
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert res.returncode == 1
    line = next(ln for ln in res.stdout.splitlines() if "foot_slide_m_per_contact_frame" in ln)
    assert "no" in line
