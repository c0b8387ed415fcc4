"""The C+RNet and C+R+FNet rows of the interaction table: the interaction module run on held-out
windows from the CNet conditions, with the shipped models. Each window leaves its object where
the conditions say, holds it still outside the predicted contact, the hands on it within it,
and the two rows differ only in their fingers."""

import numpy as np
import pytest

from hoigen.data.sequence import sequence_from_motion
from hoigen.data.synth import make_sequence
from hoigen.interaction import evaluation as E


def test_window_span_from_labels_and_from_the_object():
    labels = np.zeros((120, 4))
    labels[40:90, 0] = 1.0
    labels[44:100, 1] = 1.0
    labels[60:61, 1] = 0.0  # a one-frame flicker inside the run is cleaned away
    obj = np.zeros((120, 3))
    assert E.window_span(labels, ("left", "right"), obj) == (42, 95)  # the median ends of the two hands
    assert E.window_span(labels, ("right",), obj) == (44, 100)
    labels[:] = 0.0
    assert E.window_span(labels, ("right",), obj) is None  # no contact and the object stays
    obj[50:, 0] = np.linspace(0.0, 1.0, 70)  # ... but it moves from frame 51 on: held while it is away
    a, b = E.window_span(labels, ("right",), obj)
    assert a == 51 and b == 119  # away from its start from frame 51, at its end (within 1 cm) at frame 119
    labels[10:12, 1] = 1.0  # a run shorter than MIN_SPAN_FRAMES is not a contact
    assert E.window_span(labels, ("right",), obj) == (51, 119)


@pytest.fixture(scope="module")
def rows():
    files, entries = make_sequence(1, 0)
    motion, entry = files[0][1], entries[0]
    assert entry["kind"] == "interaction"
    gt = sequence_from_motion(motion, entry, "test", "corpus")
    grasp = entry["contact"][entry["hands"][0]][0]
    from hoigen.data.windows import window_starts

    all_starts = window_starts(gt.num_frames)
    before = [s for s in all_starts if s + 119 < grasp - 10]
    closing = [s for s in all_starts if grasp - 90 <= s <= grasp - 30]
    carry = [s for s in all_starts if s >= grasp + 30]
    starts = [before[-1], *closing, carry[0]]  # before the reach, the hands closing, the carry
    assert E.unavailable("C+RNet") is None and E.unavailable("C+R+FNet") is None
    r = E.sample_windows("C+RNet", gt, starts, seed=0, motion=motion, entry=entry)
    f = E.sample_windows("C+R+FNet", gt, starts, seed=0, motion=motion, entry=entry)
    return gt, entry, starts, r, f


def test_pipeline_windows_meet_the_conditions(rows):
    gt, entry, starts, r, f = rows
    assert len(r) == len(f) == len(starts)
    for s, seq in zip(starts, r):
        last = min(s + 119, gt.num_frames - 1)
        assert seq.num_frames == 120 and seq.object_mesh is gt.object_mesh
        np.testing.assert_allclose(seq.joints[0, :22], gt.joints[s, :22], atol=1e-3)  # the first pose
        np.testing.assert_allclose(seq.object_trans[0], gt.object_trans[s], atol=1e-6)
        np.testing.assert_allclose(seq.object_trans[-1], gt.object_trans[last], atol=1e-3)  # the end pose
        np.testing.assert_allclose(seq.object_rot[-1], gt.object_rot[last], atol=1e-3)
        held = seq.contacts[:, :2].max(-1) > 0.5
        idx = np.flatnonzero(held)
        if len(idx) == 0:  # no contact: the object never moves
            assert np.abs(seq.object_trans - seq.object_trans[0]).max() < 1e-9
            continue
        a, b = idx[0], idx[-1] + 1
        assert held[a:b].all()  # one contact span
        np.testing.assert_allclose(seq.object_trans[:a], np.repeat(seq.object_trans[:1], a, 0), atol=1e-9)
        np.testing.assert_allclose(seq.object_trans[b:], np.repeat(seq.object_trans[-1:], 120 - b, 0), atol=1e-9)


def test_the_hands_hold_what_moves_and_the_rows_differ_in_fingers_only(rows):
    from hoigen.metrics.windows import sequence_tracks

    gt, entry, starts, r, f = rows
    moved = learned = 0
    for seq, fseq in zip(r, f):
        np.testing.assert_allclose(fseq.object_trans, seq.object_trans)  # one pipeline, two finger tracks
        speed = np.linalg.norm(np.diff(seq.object_trans, axis=0), axis=-1)
        moving = np.flatnonzero(speed > 1e-4)
        if len(moving) == 0:
            continue
        moved += 1
        tracks = sequence_tracks(seq)
        touching = tracks.labels.any(-1)  # a hand's surface within 1 cm of the object
        assert touching[moving].mean() > 0.9, f"{seq.name}: hands on the object in {touching[moving].mean():.0%} of its moving frames"
        held = seq.contacts[:, :2].max(-1) > 0.5
        assert np.abs(fseq.pose_hand[held] - seq.pose_hand[held]).max() < 1e-9  # the grasp pose held in both
        a = int(np.flatnonzero(held)[0])
        if a >= 30:  # the approach's 31 frames lie in the window: FingerNet's differ from the blend
            learned += 1
            assert np.abs(fseq.pose_hand[:a] - seq.pose_hand[:a]).max() > 1e-3
        else:  # it does not fit: both blend
            assert np.abs(fseq.pose_hand - seq.pose_hand).max() < 1e-9
    assert moved >= 2 and learned >= 1  # the carry window moves the object; a window closes the hands in it
