"""The sequence type, the corpus loader and the corpus's deterministic split manifest."""

import json

import numpy as np
import pytest

from hoigen.data.sequence import (
    HELD_OUT_CATEGORIES,
    SPLITS,
    DataError,
    corpus_splits,
    load_corpus,
    read_index,
    split_of,
)
from hoigen.data.windows import canonicalize, pad, to_world, window_starts, windows
from hoigen.io.motion import load_motion


def test_corpus_index_records_the_split_manifest(small_corpus):
    index = json.loads((small_corpus / "index.json").read_text())
    splits = index["splits"]
    assert splits["held_out_categories"] == list(HELD_OUT_CATEGORIES)
    members = [i for s in SPLITS for i in splits["members"][s]]
    assert sorted(members) == list(range(index["num_sequences"]))
    assert splits == corpus_splits(index["sequences"], index["seed"])


def test_split_is_deterministic_and_held_out_categories_never_train():
    assert [split_of(i, 0, "large_box") for i in range(50)] == [split_of(i, 0, "large_box") for i in range(50)]
    assert all(split_of(i, 3, c) == "test_unseen" for i in range(20) for c in HELD_OUT_CATEGORIES)
    draws = [split_of(i, 0, None) for i in range(2000)]
    assert set(draws) == {"train", "val", "test"}
    assert 0.75 < draws.count("train") / len(draws) < 0.85  # 80 % train, 10 % val, 10 % test
    # a sequence keeps its split when the corpus grows
    small = corpus_splits([{"kind": "locomotion", "index": i} for i in range(10)], 0)["members"]
    big = corpus_splits([{"kind": "locomotion", "index": i} for i in range(30)], 0)["members"]
    assert all(set(small[s]) <= set(big[s]) for s in SPLITS)


def test_loaded_sequence_matches_the_motion_file(small_corpus, corpus_sequences):
    seq = next(s for s in corpus_sequences if s.kind == "interaction")
    m = load_motion(small_corpus / f"{seq.name}.npz")
    np.testing.assert_allclose(seq.trans, m.trans)
    np.testing.assert_allclose(seq.joints, m.joints)
    np.testing.assert_allclose(seq.object_trans, m.object_trans[0])
    assert seq.text.startswith("lift the ") and seq.object_mesh.is_watertight
    assert seq.split in SPLITS and "procedural" in seq.source and seq.phases


def test_bad_corpus_paths_say_which_file(tmp_path):
    with pytest.raises(DataError, match="is not a folder"):
        read_index(tmp_path / "nope")
    with pytest.raises(DataError, match="has no index.json"):
        read_index(tmp_path)
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(DataError, match="index.json is not valid JSON"):
        read_index(tmp_path)
    (tmp_path / "index.json").write_text(json.dumps({"seed": 0, "sequences": [
        {"id": "seq_00000", "file": "seq_00000.npz", "index": 0, "kind": "locomotion"}]}))
    with pytest.raises(DataError, match="seq_00000.npz is listed in .* but missing"):
        load_corpus(tmp_path)
    (tmp_path / "seq_00000.npz").write_bytes(b"garbage")
    with pytest.raises(DataError, match="seq_00000.npz"):
        load_corpus(tmp_path)


def test_window_starts_cover_the_sequence():
    assert window_starts(50) == [0]
    assert window_starts(120) == [0]
    assert window_starts(180) == [0, 30, 60]
    assert window_starts(200) == [0, 30, 60, 80]


def test_canonical_window_faces_plus_y_at_the_origin_and_inverts_exactly(corpus_sequences):
    from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root

    seq = next(s for s in corpus_sequences if s.kind == "interaction")
    for w in windows(seq)[:3]:
        c = w.seq
        assert np.allclose(c.trans[0, :2], 0.0, atol=1e-9)
        assert abs(float(heading_yaw_from_root(axis_angle_to_matrix(c.root_orient[0])))) < 1e-9
        np.testing.assert_allclose(c.trans[:, 2], seq.trans[w.start:w.start + 120, 2])  # heights kept
        back = to_world(c, w.frame)
        orig = seq.slice(w.start, w.start + 120)
        for f in ("trans", "joints", "object_trans", "object_rot"):
            np.testing.assert_allclose(getattr(back, f), getattr(orig, f), atol=1e-9)
        np.testing.assert_allclose(axis_angle_to_matrix(back.root_orient), axis_angle_to_matrix(orig.root_orient),
                                   atol=1e-9)


def test_known_turn_puts_what_is_ahead_on_plus_y():
    from hoigen.data.sequence import Sequence
    from hoigen.geometry.rotations import heading_rotation, matrix_to_axis_angle

    # a body at (2, 3) facing +x (scene yaw -90 deg); a joint 1 m ahead of it at height 1
    root = matrix_to_axis_angle(heading_rotation(-np.pi / 2))[None]
    joints = np.array([[[2.0, 3.0, 0.9], [3.0, 3.0, 1.0]]])
    seq = Sequence("t", np.array([[2.0, 3.0, 0.9]]), root, np.zeros((1, 63)), np.zeros((1, 90)), joints,
                   np.zeros((1, 4)))
    c, frame = canonicalize(seq)
    assert frame.yaw_rad == pytest.approx(-np.pi / 2) and frame.origin_xy == (2.0, 3.0)
    np.testing.assert_allclose(c.joints[0], [[0.0, 0.0, 0.9], [0.0, 1.0, 1.0]], atol=1e-12)


def test_short_sequence_is_padded_with_a_mask(corpus_sequences):
    seq = corpus_sequences[0].slice(0, 50)
    padded, mask = pad(seq)
    assert padded.num_frames == 120 and mask.sum() == 50 and mask[:50].all()
    np.testing.assert_array_equal(padded.trans[50:], np.repeat(seq.trans[-1:], 70, 0))
    (w,) = windows(seq)
    assert w.mask.sum() == 50 and w.seq.num_frames == 120
