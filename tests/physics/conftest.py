"""A tiny run folder for the physics tests: the default body standing still for 1 s in front of a
small box, with an interaction segment whose hands touch the box from frame 12."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoigen.body.skeleton import default_body
from hoigen.io.motion import motion_from_params, save_motion

FRAMES = 30
FIRST_CONTACT = 12
HUMAN_XY = (1.5, 1.0)
BOX_XY = (1.5, 1.6)


def standing_motion(body, frames: int = FRAMES):
    pose = body.standing_pose(HUMAN_XY, 0.0)
    T = frames

    def rep(x):
        return np.repeat(x.detach().numpy()[None].astype(float), T, 0)

    phases = {"pre_contact": [0, FIRST_CONTACT], "contact": [FIRST_CONTACT, T]}
    segments = [{"kind": "interaction", "frames": [0, T], "object": "box",
                 "contact_phases": {"left": dict(phases), "right": dict(phases)}}]
    return motion_from_params(
        body, rep(pose.trans), rep(pose.root_orient), rep(pose.pose_body), rep(pose.pose_hand),
        object_names=["box"], object_trans=np.repeat(np.array([[[*BOX_XY, 0.0]]]), T, 1),
        object_rot=np.broadcast_to(np.eye(3), (1, T, 3, 3)), segments=segments,
        meta={"body": {"name": "default", "proportions": body.proportions}})


@pytest.fixture(scope="session")
def body():
    return default_body()


@pytest.fixture(scope="session")
def run_template(tmp_path_factory, body):
    folder = tmp_path_factory.mktemp("standing_run")
    scene = {"name": "tiny", "room": {"size": [3.0, 3.0]}, "human": {"position": list(HUMAN_XY), "yaw": 0},
             "objects": [{"name": "box", "category": "small_box", "position": [*BOX_XY, 0.0], "yaw": 0}]}
    (folder / "scene.json").write_text(json.dumps(scene))
    save_motion(folder / "motion.npz", standing_motion(body))
    return folder


@pytest.fixture
def run_dir(run_template, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(run_template, out)
    return out


@pytest.fixture(scope="session")
def tracking_setup(run_template):
    import torch

    from hoigen.io.rundir import load_run
    from hoigen.physics.tracker import setup

    torch.set_num_threads(1)
    return setup(load_run(run_template))
