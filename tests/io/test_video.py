"""MP4 preview: the expected number of frames at the requested size, showing a moving scene."""

from __future__ import annotations


import imageio.v3 as iio
import numpy as np
import pytest

from hoigen.errors import HoigenError, OutputExistsError
from hoigen.io.rundir import contact_capsule_masks, load_run
from hoigen.io.video import render_video, sample_frames


MIN_PIXEL_STD = 10.0  # a uniform (blank) frame has ~0


@pytest.fixture(scope="module")
def run(tmp_path_factory, run_builder):
    return load_run(run_builder(tmp_path_factory.mktemp("run"), seconds=2.0))


def test_two_seconds_at_15_fps_is_30_frames(run):
    path = render_video(run.motion, run.body, run.scene, run.path / "preview.mp4", fps=15, size=(320, 180))
    frames = iio.imread(path)
    assert frames.shape == (30, 180, 320, 3)
    assert frames[0].std() > MIN_PIXEL_STD and frames[-1].std() > MIN_PIXEL_STD
    # The person walked and the box was lifted: first and last frames differ.
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 2.0
    with pytest.raises(OutputExistsError):
        render_video(run.motion, run.body, run.scene, path, fps=15, size=(320, 180))


def test_sample_frames():
    assert sample_frames(60, 15).tolist() == list(range(0, 60, 2))
    assert len(sample_frames(60, 24)) == 48 and sample_frames(60, 24)[-1] == 59
    assert sample_frames(1, 15).tolist() == [0]


def test_contact_masks_pick_hands_and_feet(run):
    masks = contact_capsule_masks(run.body)
    names = np.asarray(run.body.capsules.names)
    assert set(names[masks[0]]) >= {"left_palm_middle", "left_index3", "left_thumb1"}
    assert not any(n.startswith("right_") for n in names[masks[0]])
    assert set(names[masks[3]]) == {"right_heel", "right_sole", "right_toes"}


def test_bad_size_is_a_user_error(run, tmp_path):
    with pytest.raises(HoigenError, match="even"):
        render_video(run.motion, run.body, run.scene, tmp_path / "x.mp4", size=(321, 180))

