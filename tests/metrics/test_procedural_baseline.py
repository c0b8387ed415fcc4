"""The procedural baseline row: the generator re-run on a corpus task from the same conditions
(start pose, object start and goal) with its free choices drawn anew."""

from __future__ import annotations

import numpy as np
import pytest

from hoigen.data.sequence import sequence_from_motion
from hoigen.data.synth import make_sequence
from hoigen.metrics.baseline import rerun_interaction


@pytest.fixture(scope="module")
def corpus_task():
    files, entries = make_sequence(1, 0)  # an interaction of the seed-0 corpus's test split
    motion = files[0][1]
    return motion, entries[0]


def test_rerun_keeps_the_task_and_redraws_the_rest(corpus_task):
    motion, entry = corpus_task
    assert entry["kind"] == "interaction"
    gt = sequence_from_motion(motion, entry, "test", "corpus")
    run = rerun_interaction(motion, entry, seed=0)
    # same conditions: where the person starts, where the object starts and where it must end up
    np.testing.assert_allclose(run.trans[0, :2], gt.trans[0, :2], atol=1e-4)  # the scene stores 0.1 mm, the motion float32
    np.testing.assert_allclose(run.object_trans[0], gt.object_trans[0], atol=1e-4)  # the scene stores 0.1 mm, the motion float32
    np.testing.assert_allclose(run.object_trans[-1], gt.object_trans[-1], atol=1e-3)
    np.testing.assert_allclose(run.object_rot[-1], gt.object_rot[-1], atol=1e-3)
    assert run.body == gt.body
    # but not a copy of the ground truth: another motion getting there
    assert run.num_frames != gt.num_frames or not np.allclose(run.trans, gt.trans)
    again = rerun_interaction(motion, entry, seed=0)
    np.testing.assert_array_equal(again.trans, run.trans)  # deterministic per seed
