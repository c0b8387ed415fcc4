"""The CNet and navigation rows of the evaluation tables: windows sampled from a held-out
window's conditions come back in the world, meeting those conditions where the model is told them."""

import numpy as np
import pytest

from hoigen.data.sequence import sequence_from_motion
from hoigen.data.synth import make_sequence
from hoigen.data.windows import window_starts
from hoigen.diffusion.trainer import TrainConfig, train
from hoigen.interaction import evaluation as E

TINY = {"d_model": 32, "layers": 1, "heads": 2, "ff_mult": 2, "warmup_steps": 0, "ema_after": 0, "val_windows": 2}


@pytest.fixture(scope="module")
def tiny_models(tiny_cache, tmp_path_factory):
    """Barely trained coarse and nav checkpoints: the hard-masked conditions hold whatever the weights."""
    folders = {}
    for name in ("coarse", "nav"):
        out = tmp_path_factory.mktemp(name)
        train(TrainConfig(model=name, steps=1, batch_size=2, val_every=1, checkpoint_every=1, **TINY), tiny_cache, out)
        folders[name] = out
    E.use_models(**folders)
    yield folders
    E._folders.clear()
    E._loaded.clear()


def _gt(index: int, kind: str):
    files, entries = make_sequence(index, 0)
    motion, entry = files[0][1], entries[0]
    assert entry["kind"] == kind
    return sequence_from_motion(motion, entry, "test", "corpus")


def test_rows_say_what_they_cannot_sample():
    assert "unknown stage" in E.unavailable("C+R+GNet")
    with pytest.raises(ValueError, match="cannot be sampled"):
        E.sample_windows("C+R+GNet", None, [0], 0)
    with pytest.raises(ValueError, match="no evaluation stage"):
        E.use_models(grip="somewhere")


def test_coarse_windows_meet_their_conditions_in_the_world(tiny_models):
    gt = _gt(1, "interaction")
    starts = window_starts(gt.num_frames)[:3]
    seqs = E.sample_windows("CNet", gt, starts, seed=0)
    assert len(seqs) == len(starts)
    for s, seq in zip(starts, seqs):
        assert seq.num_frames == 120 and seq.object_mesh is gt.object_mesh
        last = min(s + 119, gt.num_frames - 1)  # a short tail window is padded with its last frame
        np.testing.assert_allclose(seq.joints[0, :22], gt.joints[s, :22], atol=1e-5)  # the first pose
        np.testing.assert_allclose(seq.object_trans[0], gt.object_trans[s], atol=1e-5)
        np.testing.assert_allclose(seq.object_trans[-1], gt.object_trans[last], atol=1e-5)  # the goal
        np.testing.assert_allclose(seq.object_rot[-1], gt.object_rot[last], atol=1e-5)
        for f in (29, 59, 89, 119):  # pelvis xy at the waypoints
            np.testing.assert_allclose(seq.joints[f, 0, :2], gt.joints[min(s + f, gt.num_frames - 1), 0, :2], atol=1e-5)
        # and the body parameters agree with the sampled joints (what the hand metrics use)
        from hoigen.metrics.windows import body_of

        fk, _ = body_of(seq).fk(seq.trans, seq.root_orient, seq.pose_body, seq.pose_hand)
        np.testing.assert_allclose(np.asarray(fk)[0, :22], gt.joints[s, :22], atol=1e-3)
    again = E.sample_windows("CNet", gt, starts, seed=0)
    np.testing.assert_array_equal(again[1].joints, seqs[1].joints)  # same seed, same motion


def test_navigation_windows_walk_through_the_waypoints(tiny_models):
    from hoigen.data.synth import sequence_kind

    gt = _gt(next(i for i in range(40) if sequence_kind(0, i) == "locomotion"), "locomotion")
    starts = window_starts(gt.num_frames)[:2]
    for s, seq in zip(starts, E.sample_windows("navigation", gt, starts, seed=3)):
        np.testing.assert_allclose(seq.trans[0], gt.trans[s], atol=1e-5)
        for f in (29, 59, 89, 119):
            np.testing.assert_allclose(seq.trans[f, :2], gt.trans[min(s + f, gt.num_frames - 1), :2], atol=1e-5)
