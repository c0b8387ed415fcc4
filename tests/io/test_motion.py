"""motion.npz: round trip, validation errors, joints from FK, no overwrite without force."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoigen.body.skeleton import default_body, standing_root_orient, standing_trans
from hoigen.conventions import FPS, MOTION_FILE_VERSION
from hoigen.errors import MotionFileError, OutputExistsError
from hoigen.geometry.rotations import axis_angle_to_matrix
from hoigen.io.motion import (
    MOTION_KEYS,
    Motion,
    joints_error,
    load_motion,
    motion_from_params,
    save_motion,
)

T, K = 12, 2


@pytest.fixture(scope="module")
def body():
    return default_body()


@pytest.fixture()
def motion(body) -> Motion:
    rng = np.random.default_rng(0)
    xy = np.stack([np.linspace(0, 1, T), np.zeros(T)], -1)
    contacts = np.zeros((T, 4))
    contacts[4:, 1] = 1
    contacts[:, 2:] = 1
    return motion_from_params(
        body,
        standing_trans(xy, body),
        np.tile(standing_root_orient(0.3), (T, 1)),
        rng.normal(0, 0.2, (T, 63)),
        rng.normal(0, 0.2, (T, 90)),
        contacts=contacts,
        object_names=["box", "chair"],
        object_trans=rng.normal(size=(K, T, 3)),
        object_rot=axis_angle_to_matrix(rng.normal(size=(K, T, 3))),
        segments=[
            {"kind": "navigation", "frames": [0, 4], "object": None},
            {
                "kind": "interaction",
                "frames": [4, T],
                "object": "box",
                "contact_phases": {"right": [4, T]},
            },
        ],  # fmt: skip
        meta={"seeds": [1, 2], "planner": "offline"},
    )


def _raw(path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _write_raw(path, arrays: dict) -> None:
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def test_round_trip_is_exact(tmp_path, motion):
    path = save_motion(tmp_path / "motion.npz", motion)
    loaded = load_motion(path)
    assert (
        loaded.fps == FPS and loaded.num_frames == T and loaded.duration_s == pytest.approx(T / FPS)
    )
    for key in (
        "trans",
        "root_orient",
        "pose_body",
        "pose_hand",
        "joints",
        "contacts",
        "object_trans",
        "object_rot",
    ):
        assert np.array_equal(getattr(loaded, key), getattr(motion, key)), key
        assert getattr(loaded, key).dtype == np.float32
    assert loaded.object_names == ["box", "chair"]
    assert loaded.segments == motion.segments
    assert loaded.meta == motion.meta and loaded.meta["version"] == MOTION_FILE_VERSION
    # The file has exactly the DESIGN keys and needs no pickles.
    raw = _raw(path)
    assert set(raw) == set(MOTION_KEYS)
    assert (
        raw["object_names"].dtype.kind == "U"
        and json.loads(str(raw["meta"][()]))["planner"] == "offline"
    )


def test_joints_are_the_fk_of_the_parameters(body, motion, tmp_path):
    assert joints_error(body, motion) < 1e-3
    loaded = load_motion(save_motion(tmp_path / "m.npz", motion))
    assert joints_error(body, loaded) < 1e-3
    loaded.joints[5, 20, 2] += 0.05
    assert joints_error(body, loaded) == pytest.approx(0.05, abs=1e-4)


def test_no_overwrite_without_force(tmp_path, motion):
    path = save_motion(tmp_path / "motion.npz", motion)
    before = path.read_bytes()
    motion.trans[:] += 1.0
    with pytest.raises(OutputExistsError):
        save_motion(path, motion)
    assert path.read_bytes() == before
    save_motion(path, motion, force=True)
    assert np.array_equal(load_motion(path).trans, motion.trans)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.npz"]  # no temporary left


def test_saving_an_invalid_motion_writes_nothing(tmp_path, motion):
    motion.contacts[0, 0] = 0.5
    with pytest.raises(MotionFileError, match="contacts"):
        save_motion(tmp_path / "bad.npz", motion)
    assert not (tmp_path / "bad.npz").exists()


def _rot_not_orthonormal(a):
    a["object_rot"] = a["object_rot"].copy()
    a["object_rot"][1, 3] *= 1.01


def _nan_pose(a):
    a["pose_body"] = a["pose_body"].copy()
    a["pose_body"][2, 5] = np.nan


CORRUPTIONS = {
    "missing key": ("meta", lambda a: a.pop("meta")),
    "trans shape": ("trans", lambda a: a.update(trans=a["trans"][:, :2])),
    "root_orient frames": ("root_orient", lambda a: a.update(root_orient=a["root_orient"][:-1])),
    "pose_body width": ("pose_body", lambda a: a.update(pose_body=a["pose_body"][:, :60])),
    "pose_hand width": ("pose_hand", lambda a: a.update(pose_hand=a["pose_hand"][:, :45])),
    "joints count": ("joints", lambda a: a.update(joints=a["joints"][:, :52])),
    "contacts shape": ("contacts", lambda a: a.update(contacts=a["contacts"][:, :2])),
    "object_trans count": ("object_trans", lambda a: a.update(object_trans=a["object_trans"][:1])),
    "object_rot shape": ("object_rot", lambda a: a.update(object_rot=a["object_rot"][..., :2])),
    "non-finite": ("pose_body", _nan_pose),
    "fps": ("fps", lambda a: a.update(fps=np.array(25))),
    "fps float": ("fps", lambda a: a.update(fps=np.array(30.0))),
    "contacts not binary": ("contacts", lambda a: a.update(contacts=a["contacts"] * 0.5)),
    "rotation": ("object_rot", _rot_not_orthonormal),
    "segments json": ("segments", lambda a: a.update(segments=np.array("[{'kind': 1}"))),
    "segments type": ("segments", lambda a: a.update(segments=np.array('{"kind": "navigation"}'))),
    "meta type": ("meta", lambda a: a.update(meta=np.array("[1, 2]"))),
    "meta not a string": ("meta", lambda a: a.update(meta=np.arange(3))),
    "names": ("object_names", lambda a: a.update(object_names=np.array(["box", "box"]))),
    "names not strings": ("object_names", lambda a: a.update(object_names=np.arange(2))),
    "pickled object": ("trans", lambda a: a.update(trans=np.array([None, 1], dtype=object))),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_each_validation_failure_names_the_key(tmp_path, motion, case):
    key, corrupt = CORRUPTIONS[case]
    good = save_motion(tmp_path / "good.npz", motion)
    arrays = _raw(good)
    corrupt(arrays)
    bad = tmp_path / "bad.npz"
    if case == "pickled object":
        with open(bad, "wb") as f:
            np.savez(f, **arrays)  # numpy pickles object arrays
    else:
        _write_raw(bad, arrays)
    with pytest.raises(MotionFileError) as info:
        load_motion(bad)
    message = str(info.value)
    assert f"'{key}'" in message and str(bad) in message
    assert message.count(". ") == 0  # one sentence


def test_unreadable_files_are_motion_file_errors(tmp_path):
    with pytest.raises(MotionFileError, match="does not exist"):
        load_motion(tmp_path / "nope.npz")
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(MotionFileError, match="not a readable"):
        load_motion(junk)


def test_motion_from_params_defaults(body):
    trans = np.tile(standing_trans(np.zeros(2), body), (3, 1))
    m = motion_from_params(
        body, trans, np.tile(standing_root_orient(0.0), (3, 1)), np.zeros((3, 63)), None
    )
    assert (
        m.num_objects == 0
        and m.object_trans.shape == (0, 3, 3)
        and m.object_rot.shape == (0, 3, 3, 3)
    )
    assert m.contacts.shape == (3, 4) and not m.contacts.any()
    assert m.pose_hand.shape == (3, 90) and m.joints.shape == (3, 55, 3)
    assert m.meta == {"version": MOTION_FILE_VERSION} and m.segments == []
