"""Fixtures of the output tests (export, render, view): `run_builder` makes a small run folder:
the default body walking a short way with swinging limbs and curling fingers, a box it carries,
contacts that toggle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
from hoigen.conventions import FPS, JOINT_INDEX
from hoigen.geometry.rotations import axis_angle_to_matrix, rot_z
from hoigen.io.motion import motion_from_params, save_motion

SCENE = {
    "name": "test_room",
    "room": {"size": [4.0, 3.0]},
    "human": {"position": [1.0, 1.5], "yaw": -90},
    "objects": [
        {"name": "box", "category": "small_box", "position": [2.2, 1.5, 0.0], "yaw": 0},
        {"name": "table", "category": "small_table", "position": [3.2, 0.6, 0.0], "yaw": 0, "static": True},
    ],
}


def make_run(folder: Path, seconds: float = 2.0, tracked: bool = False) -> Path:
    """Write scene.json, plan.json, motion.npz (and tracked.npz) into `folder`; return it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scene.json").write_text(json.dumps(SCENE))
    body = default_body()
    T = int(round(seconds * FPS))
    t = np.arange(T) / FPS
    phase = 2 * np.pi * t  # one stride a second
    xy = np.stack([1.0 + 0.4 * t, np.full(T, 1.5)], -1)
    trans = standing_trans(xy, body)
    trans[:, 2] += 0.01 * np.sin(2 * phase)
    root_orient = standing_root_orient(np.full(T, -np.pi / 2) + 0.1 * np.sin(phase))
    pose_body = np.zeros((T, 21, 3))
    swing = 0.5 * np.sin(phase)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        pose_body[:, JOINT_INDEX[f"{side}_hip"] - 1, 0] = sign * swing
        pose_body[:, JOINT_INDEX[f"{side}_knee"] - 1, 0] = 0.4 * (1 + np.sin(phase + sign * 1.0))
        pose_body[:, JOINT_INDEX[f"{side}_shoulder"] - 1, 2] = -sign * 1.1  # arms down from T-pose
        pose_body[:, JOINT_INDEX[f"{side}_elbow"] - 1, 1] = sign * 0.6 * (1 + np.sin(phase))
    pose_body[:, JOINT_INDEX["spine2"] - 1, 1] = 0.2 * np.sin(phase)
    pose_hand = np.zeros((T, 30, 3))
    pose_hand[:, :, 2] = 0.4 * (1 + np.sin(phase))[:, None]  # fingers curl and open
    contacts = np.zeros((T, 4))
    contacts[T // 2:, 0:2] = 1  # hands hold the box in the second half
    contacts[:, 2] = np.sin(phase) > 0
    contacts[:, 3] = np.sin(phase) <= 0
    box_trans = np.repeat(np.array([[2.2, 1.5, 0.0]]), T, 0)
    lift = np.clip((t - seconds / 2) / (seconds / 2), 0, 1)
    box_trans[:, 2] = 0.5 * lift
    box_trans[:, 0] -= 0.3 * lift
    box_rot = np.asarray(rot_z(0.8 * lift)) @ np.asarray(axis_angle_to_matrix(np.zeros(3)))
    table_trans = np.repeat(np.array([[3.2, 0.6, 0.0]]), T, 0)
    table_rot = np.repeat(np.eye(3)[None], T, 0)
    segments = [
        {"kind": "navigation", "frames": [0, T // 2], "object": "box"},
        {"kind": "interaction", "frames": [T // 2, T], "object": "box"},
    ]
    motion = motion_from_params(
        body, trans, root_orient, pose_body.reshape(T, 63), pose_hand.reshape(T, 90), contacts,
        ["box", "table"], np.stack([box_trans, table_trans]), np.stack([box_rot, table_rot]),
        segments, {"scene_path": "scene.json"},
    )
    save_motion(folder / "motion.npz", motion)
    if tracked:
        off = motion_from_params(
            body, trans + np.array([0.0, 0.05, 0.0]), root_orient, pose_body.reshape(T, 63) * 0.8,
            pose_hand.reshape(T, 90), contacts, ["box", "table"],
            np.stack([box_trans, table_trans]), np.stack([box_rot, table_rot]), segments,
        )
        save_motion(folder / "tracked.npz", off)
    plan = {
        "instruction": "move the box", "scene": "test_room", "relations": [],
        "scene_map": [{"object": "box", "position": [1.9, 1.5, 0.0], "yaw": 45.0}],
        "steps": [{
            "object": "box", "action": "lift the box, move the box, put down the box",
            "start": {"position": [2.2, 1.5, 0.0], "yaw": 0.0},
            "goal": {"position": [1.9, 1.5, 0.0], "yaw": 45.0},
            "approach_path": [[1.0, 1.5], [1.5, 1.6], [1.8, 1.5]],
            "carry_path": [[2.2, 1.5], [2.0, 1.2], [1.9, 1.5]],
        }],
        "llm": {"backend": "offline", "model": None, "attempts": 1},
    }
    (folder / "plan.json").write_text(json.dumps(plan))
    return folder


@pytest.fixture(scope="session")
def run_builder():
    """`make_run(folder, seconds=2.0, tracked=False) -> Path` for module-scoped fixtures."""
    return make_run
