"""The real-dataset loaders on small files written in each dataset's layout (key names, shapes,
dtypes): FullBodyManipulation (OMOMO / CHOIS), GRAB, AMASS SMPL-X + HumanML3D."""

import json

import joblib
import numpy as np
import pytest
import trimesh

from hoigen.data.real import (
    load_amass,
    load_amass_sequence,
    load_grab,
    load_omomo,
    omomo_split,
)
from hoigen.data.sequence import DataError
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_rotation,
    matrix_to_axis_angle,
)

T = 12


def _walk(T, fps):
    rng = np.random.default_rng(0)
    root = np.repeat(matrix_to_axis_angle(heading_rotation(0.3))[None], T, 0).astype(np.float32)
    trans = np.stack([np.linspace(0, 1, T), np.zeros(T), np.full(T, 0.93)], 1).astype(np.float32)
    return trans, root, (0.1 * rng.normal(size=(T, 63))).astype(np.float32)


@pytest.fixture()
def omomo(tmp_path):
    box = trimesh.creation.box((0.4, 0.3, 0.5))
    (tmp_path / "captured_objects").mkdir()
    box.export(tmp_path / "captured_objects" / "largebox_cleaned_simplified.obj")
    (tmp_path / "omomo_text_anno_json_data").mkdir()
    (tmp_path / "contact_labels_w_semantics_npy_files").mkdir()
    data = {}
    for k, name in enumerate(["sub3_largebox_000", "sub16_largebox_001", "sub4_vacuum_000"]):
        trans, root, pose = _walk(T, 30)
        data[k] = {"seq_name": name, "betas": np.zeros((1, 16), np.float32), "gender": "male", "trans": trans,
                   "root_orient": root, "pose_body": pose, "rest_offsets": np.zeros((24, 3), np.float32),
                   "trans2joint": np.array([0.0, 0.0, -0.1], np.float32),
                   "obj_trans": np.tile(np.array([[0.5], [0.4], [0.0]], np.float32), (T, 1, 1)),
                   "obj_rot": np.tile(np.eye(3, dtype=np.float32), (T, 1, 1)), "obj_scale": np.ones(T, np.float32)}
        (tmp_path / "omomo_text_anno_json_data" / f"{name}.json").write_text(
            json.dumps({name: "Lift the largebox and put it down."}))
        np.save(tmp_path / "contact_labels_w_semantics_npy_files" / f"{name}.npy",
                np.tile(np.array([0, 1, 1, 1], np.float32), (T, 1)))
    joblib.dump({0: data[0], 2: data[2]}, tmp_path / "train_diffusion_manip_seq_joints24.p")
    joblib.dump({0: data[1]}, tmp_path / "test_diffusion_manip_seq_joints24.p")
    return tmp_path


def test_omomo_layout_loads_with_a_pickle_warning(omomo):
    said = []
    (seq,) = load_omomo(omomo, "train", warn=said.append)  # the vacuum sequence is skipped
    assert len(said) == 1 and "runs code from a pickle" in said[0] and "train_diffusion" in said[0]
    assert seq.name == "sub3_largebox_000" and seq.split == "train" and seq.object_category == "largebox"
    assert seq.text == "Lift the largebox and put it down."
    np.testing.assert_allclose(seq.trans[:, 2], 0.93 + 0.1, atol=1e-6)  # pelvis = trans - trans2joint
    np.testing.assert_allclose(seq.joints[:, 0], seq.trans, atol=1e-5)
    np.testing.assert_allclose(seq.object_trans, np.tile([0.5, 0.4, 0.0], (T, 1)))
    assert seq.contacts.shape == (T, 4) and seq.contacts[0].tolist() == [0, 1, 1, 1]
    assert "default-body FK" in seq.source and seq.object_mesh.bounds.tolist() == [[-0.2, -0.15, -0.25],
                                                                                    [0.2, 0.15, 0.25]]
    (test,) = load_omomo(omomo, "test", warn=lambda m: None)
    assert test.split == "test" and omomo_split("sub15_x_000") == "train" and omomo_split("sub17_x_0") == "test"


def test_omomo_errors_name_the_file(omomo, tmp_path_factory):
    with pytest.raises(DataError, match="train_diffusion_manip_seq_joints24.p is missing; pass the Full"):
        load_omomo(tmp_path_factory.mktemp("empty"), warn=lambda m: None)
    (omomo / "test_diffusion_manip_seq_joints24.p").write_bytes(b"not a pickle")
    with pytest.raises(DataError, match="test_diffusion_manip_seq_joints24.p is not a readable joblib pickle"):
        load_omomo(omomo, "test", warn=lambda m: None)
    bad = joblib.load(omomo / "train_diffusion_manip_seq_joints24.p")
    bad[0]["pose_body"] = bad[0]["pose_body"][:, :60]
    joblib.dump(bad, omomo / "train_diffusion_manip_seq_joints24.p")
    with pytest.raises(DataError, match=r"'pose_body' of sub3_largebox_000 has shape \(12, 60\), expected \(T, 63\)"):
        load_omomo(omomo, warn=lambda m: None)
    (omomo / "captured_objects" / "largebox_cleaned_simplified.obj").unlink()
    bad[0]["pose_body"] = np.zeros((T, 63))
    joblib.dump(bad, omomo / "train_diffusion_manip_seq_joints24.p")
    with pytest.raises(DataError, match="largebox_cleaned_simplified.obj is missing"):
        load_omomo(omomo, warn=lambda m: None)


def _grab_file(folder, fps=120, hand=45):
    n = 4 * T
    trans, root, pose = _walk(n, fps)
    body = {"params": {"transl": trans, "global_orient": root, "body_pose": pose,
                       "left_hand_pose": np.zeros((n, hand), np.float32),
                       "right_hand_pose": np.zeros((n, hand), np.float32)}, "vtemp": "tools/subject_meshes/male/s1.ply"}
    obj = {"params": {"transl": np.tile(np.array([0.3, 0.3, 0.8], np.float32), (n, 1)),
                      "global_orient": np.zeros((n, 3), np.float32)},
           "object_mesh": "tools/object_meshes/contact_meshes/mug.ply"}
    np.savez(folder / "mug_drink_1.npz", body=body, object=obj, contact={"body": np.zeros((n, 10), np.int8)},
             framerate=np.array(fps), gender=np.array("male"), sbj_id=np.array("s1"), obj_name=np.array("mug"),
             motion_intent=np.array("drink"), n_frames=np.array(n))


def test_grab_layout_loads_resampled_to_30_fps(tmp_path):
    (tmp_path / "grab" / "s1").mkdir(parents=True)
    (tmp_path / "tools" / "object_meshes" / "contact_meshes").mkdir(parents=True)
    trimesh.creation.cylinder(0.04, 0.1).export(tmp_path / "tools/object_meshes/contact_meshes/mug.ply")
    _grab_file(tmp_path / "grab" / "s1")
    said = []
    (seq,) = load_grab(tmp_path, warn=said.append)
    assert len(said) == 1 and "pickle" in said[0]
    assert seq.num_frames == T and seq.fps == 30  # 48 frames at 120 fps span 47/120 s: 12 frames at 30
    assert seq.text == "drink the mug" and seq.object_name == "mug" and "120 fps resampled to 30" in seq.source
    np.testing.assert_allclose(seq.object_rot, np.broadcast_to(np.eye(3), (T, 3, 3)), atol=1e-6)
    np.testing.assert_allclose(seq.trans[:, 0], np.linspace(0, 1, 4 * T)[::4], atol=1e-6)
    _grab_file(tmp_path / "grab" / "s1", hand=24)
    with pytest.raises(DataError, match="left_hand_pose has 24 values per frame \\(PCA\\)"):
        load_grab(tmp_path, warn=lambda m: None)


def test_amass_and_humanml3d_texts(tmp_path):
    amass = tmp_path / "AMASS" / "KIT" / "3"
    amass.mkdir(parents=True)
    trans, root, pose = _walk(2 * T, 60)
    np.savez(amass / "walk_01_stageii.npz", trans=trans, root_orient=root, pose_body=pose,
             pose_hand=np.zeros((2 * T, 90), np.float32), betas=np.zeros(16), mocap_frame_rate=np.array(60.0),
             gender=np.array("female"), surface_model_type=np.array("smplx"))
    poses = np.zeros((2 * T, 165), np.float32)
    poses[:, :3], poses[:, 3:66] = root, pose
    np.savez(amass / "walk_02_poses.npz", trans=trans, poses=poses, betas=np.zeros(16), mocap_framerate=np.array(60.0))
    np.savez(amass / "shape.npz", betas=np.zeros(16))
    (tmp_path / "HumanML3D" / "texts").mkdir(parents=True)
    (tmp_path / "HumanML3D" / "texts" / "walk_01_stageii.txt").write_text(
        "a person walks forward.#a/DET person/NOUN walk/VERB forward/ADV#0.0#0.0\nsomeone walks.#x#0.0#0.0\n")
    a, b = load_amass(tmp_path / "AMASS", tmp_path / "HumanML3D")
    assert a.text == "a person walks forward." and b.text == ""
    assert a.num_frames == b.num_frames == T and a.kind == "locomotion"  # 60 -> 30 fps
    np.testing.assert_allclose(a.pose_body, b.pose_body, atol=1e-6)
    np.testing.assert_allclose(axis_angle_to_matrix(a.pose_body.reshape(T, 21, 3)),
                               axis_angle_to_matrix(pose[::2].reshape(T, 21, 3)), atol=1e-5)
    assert a.contacts[:, 2:].all()  # feet flat on the floor all along
    # HumanML3D's own names through its index.csv: a clip of 6 frames at 20 fps = 9 frames at 30
    (tmp_path / "HumanML3D" / "index.csv").write_text(
        "source_path,start_frame,end_frame,new_name\n./pose_data/KIT/3/walk_01_stageii.npy,2,8,000007.npy\n")
    (tmp_path / "HumanML3D" / "texts" / "000007.txt").write_text("a person takes a step.#x#0.0#0.0\n")
    (clip,) = load_amass(tmp_path / "AMASS", tmp_path / "HumanML3D")
    assert clip.name == "000007" and clip.text == "a person takes a step." and clip.num_frames == 9
    np.testing.assert_allclose(clip.trans, a.trans[3:12])


def test_amass_errors_name_the_file(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, trans=np.zeros((3, 3)), poses=np.zeros((3, 156)), mocap_frame_rate=np.array(120.0))
    with pytest.raises(DataError, match=r"x.npz: 'poses' \(SMPL-X: 55 joints x 3\) has shape \(3, 156\)"):
        load_amass_sequence(p)
    np.savez(p, trans=np.zeros((3, 3)))
    with pytest.raises(DataError, match="x.npz has no 'mocap_frame_rate'"):
        load_amass_sequence(p)
    p.write_bytes(b"PK garbage")
    with pytest.raises(DataError, match="x.npz holds Python objects or is damaged"):
        load_amass_sequence(p)
    with pytest.raises(DataError, match="nothing is missing; pass the AMASS"):
        load_amass(tmp_path / "nothing")
