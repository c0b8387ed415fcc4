"""The learned generator end to end (issue 14) on a short scene with the shipped models: the
motion meets the same quality bounds as the procedural generator's (object at its goal, hands on
it whenever it moves, never through the floor, feet planted, no joint jumps, hands on the surface
while holding), its pieces join without jumps, and the ablation stages are real alternatives."""

import numpy as np
import pytest

from hoigen.body.skeleton import default_body
from hoigen.errors import HoigenError
from hoigen.io.plan import parse_plan
from hoigen.scene import parse_scene
from hoigen.synthesis import check_generator, generate

SCENE = {
    "name": "short", "room": {"size": [5.0, 4.0]}, "human": {"position": [1.0, 1.0], "yaw": 0},
    "objects": [{"name": "table", "category": "small_table", "position": [2.2, 2.7, 0.0], "yaw": 0},
                {"name": "box", "category": "small_box", "position": [2.2, 2.7, 0.5], "yaw": 0},
                {"name": "stand", "category": "small_table", "position": [3.6, 1.2, 0.0], "yaw": 0}],
}
PLAN = {
    "instruction": "move the box", "scene": "short", "relations": [], "scene_map": [],
    "steps": [{"object": "box", "action": "lift the box, move the box, put down the box",
               "start": {"position": [2.2, 2.7, 0.5], "yaw": 0.0},
               "goal": {"position": [3.6, 1.2, 0.5], "yaw": 90.0}}],
    "llm": {"backend": "replay", "model": None, "attempts": 1},
}
BOUNDS = ("goal_position_error_max_m", "goal_yaw_error_max_deg", "unheld_object_frames", "min_foot_height_m",
          "foot_slide_m_per_contact_frame", "joint_speed_violations", "angular_speed_violations",
          "contact_gap_max_m", "contact_penetration_max_m", "resting_error_max_m")


@pytest.fixture(scope="module")
def made():
    scene, body = parse_scene(SCENE), default_body()
    motion, timings = generate(parse_plan(PLAN), scene, body, seed=0, generator="diffusion")
    return scene, body, motion, timings


def test_the_diffusion_generator_meets_the_procedural_bounds(made):
    from hoigen.data.stats import quality_figures, sequence_quality
    from hoigen.metrics.bounds import QUALITY_BOUNDS, meets_bound

    scene, body, motion, _ = made
    goals = {"box": {"position": PLAN["steps"][0]["goal"]["position"], "yaw": 90.0}}
    q, pen = sequence_quality(motion, body, scene, goals=goals)
    figures = quality_figures(q, pen)
    failing = {k: figures[k] for k in BOUNDS if not meets_bound(k, figures[k])}
    assert not failing, f"bounds not met: {failing} (bounds {[QUALITY_BOUNDS[k] for k in failing]})"
    i = motion.object_names.index("box")
    assert np.linalg.norm(motion.object_trans[i, -1] - np.array([3.6, 1.2, 0.5])) < 1e-4  # exactly at its goal
    # It moved: lifted off its table while held.
    assert motion.object_trans[i, :, 2].max() > 0.55


def test_segments_tile_the_motion_and_join_without_jumps(made):
    _, body, motion, _ = made
    segs = motion.segments
    assert [s["kind"] for s in segs] == ["navigation", "interaction"]
    assert segs[0]["frames"][0] == 0 and segs[-1]["frames"][1] == motion.num_frames
    assert segs[0]["frames"][1] == segs[1]["frames"][0]
    joints, _ = body.fk(motion.trans.astype(float), motion.root_orient.astype(float), motion.pose_body.astype(float),
                        motion.pose_hand.astype(float))
    speed = np.linalg.norm(np.diff(joints[:, :22], axis=0), axis=-1).max(1) * 30  # m/s, the fastest joint
    seam = segs[1]["frames"][0]
    assert speed[seam - 3:seam + 3].max() < 4.0  # no joint jumps where the walk hands over
    inter = segs[1]
    held = [p["contact"] for p in inter["contact_phases"].values() if "contact" in p]
    assert held  # at least one hand holds the box
    for a, b in held:
        assert inter["frames"][0] < a < b < inter["frames"][1]
    assert [p["name"] for p in inter["phases"]] == ["reach", "lift", "carry", "put_down", "release"]


def test_meta_names_the_stages_and_checkpoints(made):
    *_, motion, timings = made
    assert motion.meta["stages"] == "full" and motion.meta["sampler"] == "ddim50"
    assert set(motion.meta["checkpoints"]) == {"coarse", "refine", "finger", "nav"}
    assert len(timings["steps_s"]) == 1


def test_the_cnet_ablation_is_coarsenet_alone(made):
    """CNet: no RefineNet, no post-processing: the hands do not follow the object exactly (the
    full model's post-processing is what puts them on it)."""
    from hoigen.data.stats import sequence_quality

    scene, body, full, _ = made
    motion, _ = generate(parse_plan(PLAN), scene, body, seed=0, generator="diffusion", options={"stages": "cnet"})
    assert motion.meta["stages"] == "cnet" and set(motion.meta["checkpoints"]) == {"coarse", "nav"}
    assert set(np.unique(motion.contacts)) <= {0.0, 1.0}  # CoarseNet's foot labels thresholded: a valid motion file
    nav = full.segments[0]["frames"]
    np.testing.assert_allclose(motion.trans[:nav[1]], full.trans[:nav[1]])  # the same walk
    q_full, _ = sequence_quality(full, body, scene)
    q_cnet, _ = sequence_quality(motion, body, scene)
    assert q_cnet.contact_gap_max_m > q_full.contact_gap_max_m


def test_generator_options_are_checked_in_one_sentence():
    with pytest.raises(HoigenError, match="stages"):
        check_generator("diffusion", {"stages": "fnet"})
    with pytest.raises(HoigenError, match="has no option stages"):
        check_generator("procedural", {"stages": "full"})
    check_generator("diffusion", {"stages": "cnet+rnet"})
