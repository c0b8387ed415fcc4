"""The procedural corpus: files and index, determinism in the seed (whatever the workers),
resuming, the quality bounds on every sequence, and the stats command."""

import json

import numpy as np
import pytest

from hoigen.data.stats import corpus_stats, sequence_quality
from hoigen.data.synth import CORPUS_CATEGORIES, make_sequence, synth_corpus
from hoigen.errors import OutputExistsError
from hoigen.io.motion import load_motion

N = 6
ARRAYS = ("trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts", "object_trans", "object_rot")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    synth_corpus(d, N, seed=0, workers=2)
    return d


def test_index_lists_every_file_with_kind_action_object_and_phases(corpus):
    index = json.loads((corpus / "index.json").read_text())
    assert index["seed"] == 0 and index["num_sequences"] == N
    entries = index["sequences"]
    kinds = {e["kind"] for e in entries}
    assert {"interaction", "locomotion", "finger_approach", "finger_release"} <= kinds
    assert sum(e["kind"] in ("interaction", "locomotion") for e in entries) == N
    for e in entries:
        m = load_motion(corpus / e["file"])
        assert m.num_frames == e["frames"] and m.contacts.shape == (e["frames"], 4)
        assert e["phases"] and all(p["frames"][0] < p["frames"][1] for p in e["phases"])
        if e["kind"] == "interaction":
            noun = e["action"].split(",")[0].removeprefix("lift the ")
            assert e["action"] == f"lift the {noun}, move the {noun}, put down the {noun}"
            assert e["category"] in CORPUS_CATEGORIES and e["object"] in m.object_names
            assert m.meta["goals"][e["object"]] and m.meta["scene"]["objects"]
        if e["kind"].startswith("finger_"):
            assert e["frames"] == 31  # 1 s before the grasp / after the release, at 30 fps
            held = m.contacts[:, :2].max(axis=1)
            assert held[-1 if e["kind"] == "finger_approach" else 0] == 1


def test_same_seed_same_arrays_whatever_the_workers(corpus):
    index = json.loads((corpus / "index.json").read_text())
    for i in (0, 2):
        files, entries = make_sequence(i, 0)
        assert [e["file"] for e in entries] == [e["file"] for e in index["sequences"] if e["index"] == i]
        for name, motion in files:
            stored = load_motion(corpus / name)
            for key in ARRAYS:
                np.testing.assert_array_equal(getattr(motion, key).astype(np.float32), getattr(stored, key))
    other, _ = make_sequence(0, 1)
    assert not np.array_equal(other[0][1].trans, load_motion(corpus / "seq_00000.npz").trans)


def test_resume_keeps_written_sequences_and_other_seed_needs_force(corpus):
    stamps = {p.name: p.stat().st_mtime_ns for p in corpus.glob("seq_*.npz")}
    (corpus / "seq_00001.npz").unlink()
    synth_corpus(corpus, N, seed=0, workers=1)
    again = {p.name: p.stat().st_mtime_ns for p in corpus.glob("seq_*.npz")}
    assert (corpus / "seq_00001.npz").is_file()
    unchanged = [n for n in stamps if not n.startswith("seq_00001")]
    assert all(again[n] == stamps[n] for n in unchanged)
    with pytest.raises(OutputExistsError):
        synth_corpus(corpus, N, seed=5)


def test_every_sequence_meets_the_quality_bounds(corpus):
    index = json.loads((corpus / "index.json").read_text())
    for e in index["sequences"]:
        if e["kind"] not in ("interaction", "locomotion"):
            continue
        m = load_motion(corpus / e["file"])
        q, contact_penetration = sequence_quality(m)
        assert q.problems() == [], e["id"]
        assert q.foot_slide_m_per_contact_frame < 0.005 and q.min_foot_height_m > -0.005
        if e["kind"] == "interaction":
            assert contact_penetration <= 0.005 and q.contact_gap_max_m <= 0.01
            assert q.resting_error_max_m <= 0.005
            pos_err, yaw_err = q.goal_errors[e["object"]]
            assert pos_err <= 0.05 and yaw_err <= 10.0


def test_stats_counts_durations_and_contact_ratios(corpus):
    s = corpus_stats(corpus, quality=False)
    assert s["sequences"] == N and s["kinds"]["finger_approach"] == s["kinds"]["interaction"]
    assert s["duration_s"]["interaction"]["mean"] > 5.0
    assert 0.1 < s["contact_ratio"]["hands"] < 0.9 and s["contact_ratio"]["feet"] > 0.9
    from typer.testing import CliRunner

    from hoigen.cli import app

    result = CliRunner().invoke(app, ["data", "stats", str(corpus), "--sample", "0"])
    assert result.exit_code == 0, result.output
    assert "interaction" in result.output and "contact ratio" in result.output


def test_locomotion_path_folded_back_at_the_square_is_cut():
    """Seed 2, sequence 64 draws a point that the room's square clips onto its edge: the drawn
    path runs down the edge and back up (a 136 deg corner), which the walk made with a stop and a
    turn on the spot (23 % of its frames). The corner is cut: no corner of the walked path is
    sharper than 100 deg, and the walk turns on the spot for under 10 % of its frames."""
    from hoigen.conventions import yaw_of_vector
    from hoigen.geometry.rotations import wrap_angle
    from hoigen.metrics.naturalness import heading_yaw, turn_in_place_fraction

    files, entries = make_sequence(64, 2)
    m = files[0][1]
    assert entries[0]["kind"] == "locomotion"
    path = np.asarray(m.segments[0]["path"], float)
    seg = np.diff(path, axis=0)
    seg = seg[np.linalg.norm(seg, axis=1) > 1e-6]
    corners = np.degrees(np.abs(wrap_angle(np.diff(yaw_of_vector(seg)))))
    assert corners.max() <= 100.0
    assert turn_in_place_fraction(heading_yaw(m.root_orient), m.trans, 30.0) < 0.10
