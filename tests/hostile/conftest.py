"""Fixtures of the hostile-input suite: the CLI run in-process, a secret in the environment, and
the inputs every case starts from (a small scene, a relation program, a plan folder and a motion
folder, made once per session and copied per case)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hostile import PROGRAM, SCENE, SECRET, Result, snapshot, write_json  # noqa: E402


@pytest.fixture(autouse=True)
def _secret_and_quiet_env(monkeypatch):
    """Every case runs with an API key in the environment (so any leak is caught) and no proxy."""
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("COLUMNS", "200")


@pytest.fixture
def cli(capsys):
    """Run `hoigen ARGS...` in-process; returns Result(code, stdout, stderr)."""
    from hoigen.cli import run

    def invoke(*args) -> Result:
        capsys.readouterr()
        code = run([str(a) for a in args])
        captured = capsys.readouterr()
        return Result(code, captured.out, captured.err)

    return invoke


@pytest.fixture(scope="session")
def made(tmp_path_factory):
    """Inputs made once: scene.json, program.json, a plan folder (plan.json, plan.png,
    scene.json) and a motion folder (a 10-frame standing motion without objects)."""
    from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
    from hoigen.io.motion import motion_from_params, save_motion
    from hoigen.planner.pipeline import plan_scene

    root = tmp_path_factory.mktemp("hostile_inputs")
    scene = write_json(root / "scene.json", SCENE)
    program = write_json(root / "program.json", PROGRAM)
    plan_scene(scene, "put the box next to the shelf", llm=f"replay:{program}", out_dir=root / "plan")
    body = default_body()
    T = 10
    trans = standing_trans(np.stack([np.linspace(1.0, 1.2, T), np.full(T, 1.5)], -1), body)
    motion = motion_from_params(body, trans, standing_root_orient(np.zeros(T)), np.zeros((T, 63)), None,
                                meta={"body": {"name": body.name, "proportions": dict(body.proportions)}})
    save_motion(root / "motion" / "motion.npz", motion)
    return {"root": root, "scene": scene, "program": program, "plan": root / "plan",
            "motion": root / "motion"}


@pytest.fixture
def case(tmp_path, made):
    """A fresh folder for one case with copies of the made inputs: scene.json, program.json,
    plan/ and motion/; `case.before()` snapshots it."""

    class Case:
        root = tmp_path
        scene = tmp_path / "scene.json"
        program = tmp_path / "program.json"
        plan = tmp_path / "plan"
        motion = tmp_path / "motion"

        def before(self):
            return snapshot(tmp_path)

    shutil.copy(made["scene"], Case.scene)
    shutil.copy(made["program"], Case.program)
    shutil.copytree(made["plan"], Case.plan)
    shutil.copytree(made["motion"], Case.motion)
    return Case()
