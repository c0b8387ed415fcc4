"""Natural walking turns and gait: turning within the walk instead of on the spot, the short way
round, back steps before turning away from something in front, a smooth pelvis height, the head
leading turns and a lean-back under load."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hoigen.body.skeleton import default_body, params_to_local_rotmats
from hoigen.conventions import FPS, JOINT_INDEX, facing_vector
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    heading_yaw_from_root,
    wrap_angle,
)
from hoigen.metrics.motion import (
    angular_speed_violations,
    foot_slide_per_contact_frame,
    joint_speed_violations,
)
from hoigen.procedural.locomotion import CARRY_LEAN_BACK_RAD_PER_KG, walk
from hoigen.procedural.posture import clip_fk, foot_world_points, standing_state
from hoigen.procedural.sequence import LEAD_IN_M, _ahead_of, with_lead_in

# Turning on the spot: pelvis yaw rate above this while the pelvis moves slower than that.
SPOT_YAW_RATE_RAD_S = np.radians(30.0)
SPOT_SPEED_MPS = 0.25
MAX_SPOT_FRACTION = 0.10
MAX_PELVIS_ACC_P95_MPS2 = 4.5  # captured walking: ~3-5 m/s^2
WALKING_MPS = 0.3


@pytest.fixture(scope="module")
def body():
    return default_body()


MAX_SLIDE_M = 0.005
MIN_FOOT_Z_M = -0.005


def final_yaw(clip) -> float:
    return float(heading_yaw_from_root(axis_angle_to_matrix(clip.root_orient[-1])))


def assert_quality(body, clip, start) -> None:
    """Frame 0 is the start; planted feet do not slide, no foot below the floor, human joint
    and angular speeds, a foot always down, ends with both feet down."""
    s = start.frame(-1)
    for key in ("trans", "root_orient", "pose_body", "pose_hand"):
        np.testing.assert_array_equal(getattr(clip, key)[0], getattr(s, key)[0])
    joints, G = clip_fk(body, clip)
    assert foot_slide_per_contact_frame(joints, clip.contacts) < MAX_SLIDE_M
    assert foot_world_points(body, joints, G)[..., 2].min() > MIN_FOOT_Z_M
    assert not joint_speed_violations(joints)
    assert not angular_speed_violations(params_to_local_rotmats(clip.root_orient, clip.pose_body, clip.pose_hand))
    assert ((clip.contacts[:, 2] + clip.contacts[:, 3]) > 0).all()
    assert (clip.contacts[-5:, 2:] == 1).all()


def pelvis_yaw(clip) -> np.ndarray:
    """Unwrapped pelvis heading (T,) radians."""
    return np.unwrap(heading_yaw_from_root(axis_angle_to_matrix(clip.root_orient.astype(float))))


def spot_turn_fraction(clip) -> float:
    speed = np.linalg.norm(np.gradient(clip.trans[:, :2].astype(float), axis=0), axis=1) * FPS
    rate = np.abs(np.gradient(pelvis_yaw(clip))) * FPS
    return float(np.mean((rate > SPOT_YAW_RATE_RAD_S) & (speed < SPOT_SPEED_MPS)))


def pelvis_acc_p95(clip) -> float:
    p = clip.trans.astype(float)
    speed = np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=1) * FPS
    acc = np.abs(np.diff(p[:, 2], 2)) * FPS**2
    return float(np.percentile(acc[speed[1:-1] > WALKING_MPS], 95))


def test_a_path_off_the_facing_is_turned_into_within_the_walk(body):
    """A path 90 deg to the right: no turn on the spot, the first stretch along the facing."""
    start = standing_state(body, [0.0, 0.0], 0.0)
    path = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]])
    clip = walk(body, start, path, rng=3)
    assert_quality(body, clip, start)
    assert not any(p["name"] == "turn_in_place" for p in clip.phases)
    assert spot_turn_fraction(clip) < MAX_SPOT_FRACTION
    yaw = pelvis_yaw(clip)
    moved = np.linalg.norm(clip.trans[:, :2] - clip.trans[0, :2], axis=1)
    # The first 20 cm are walked within 30 deg of the start facing (tangent to it), then it turns right.
    assert np.abs(yaw[moved < 0.2]).max() < np.radians(30.0)
    assert abs(wrap_angle(final_yaw(clip) + np.pi / 2)) < np.radians(10.0)
    # The short way round: right (negative yaw), never beyond the shortest turn by more than 30 deg.
    assert yaw.max() < np.radians(5.0) and yaw.min() > -np.pi / 2 - np.radians(30.0)


@pytest.mark.parametrize("turn_sign", [1.0, -1.0])
def test_a_path_behind_starts_with_back_steps_and_turns_the_short_way(body, turn_sign):
    """A 170 deg turn: back steps first (the person stood at a table), then the turn within the
    walk, the short way round."""
    start = standing_state(body, [0.0, 0.0], 0.0)
    heading = np.radians(170.0) * turn_sign
    path = np.array([[0.0, 0.0]]) + np.linspace(0.3, 3.0, 4)[:, None] * facing_vector(heading)[None]
    clip = walk(body, start, path, rng=5)
    assert_quality(body, clip, start)
    assert clip.phases[0]["name"] in ("stand", "back_step") and any(p["name"] == "back_step" for p in clip.phases)
    first = next(p for p in clip.phases if p["name"] == "back_step")
    # The back steps move the pelvis backward, away from what is in front.
    back = clip.trans[first["end"], :2] - clip.trans[0, :2]
    assert back @ facing_vector(0.0) < -0.15
    assert spot_turn_fraction(clip) < MAX_SPOT_FRACTION
    yaw = pelvis_yaw(clip)
    rotation = yaw[-1] - yaw[0]
    assert np.sign(rotation) == turn_sign  # the short way
    assert abs(rotation) < np.radians(170.0 + 45.0)
    assert np.linalg.norm(clip.trans[-1, :2] - path[-1]) < 0.1


@pytest.mark.parametrize("turn_sign", [1.0, -1.0])
def test_with_no_room_ahead_a_quarter_turn_is_a_step_back_turning_not_a_turn_on_the_spot(body, turn_sign):
    """A path 100 deg off the facing, walked with no room ahead for an arc (room_scale -1, what
    the carry tries when an arc takes the box into the shelf it came off): back steps first that
    move the pelvis 0.3 m or more back turning toward the path, the rest turned within the walk,
    and less of it turning on the spot than with the turn on the spot of room_scale 0 (the only
    way before)."""
    start = standing_state(body, [0.0, 0.0], 0.0)
    heading = np.radians(100.0) * turn_sign
    path = np.array([[0.0, 0.0]]) + np.linspace(0.3, 3.0, 4)[:, None] * facing_vector(heading)[None]
    clip = walk(body, start, path, rng=5, room_scale=-1.0)
    assert_quality(body, clip, start)
    first = clip.phases[0] if clip.phases[0]["name"] == "back_step" else clip.phases[1]
    assert first["name"] == "back_step"
    back = clip.trans[first["end"], :2] - clip.trans[0, :2]
    assert back @ facing_vector(0.0) < -0.3
    yaw = pelvis_yaw(clip)
    assert turn_sign * (yaw[first["end"]] - yaw[0]) > np.radians(20.0)  # toward the path, from back there
    assert spot_turn_fraction(clip) < MAX_SPOT_FRACTION
    assert np.sign(yaw[-1] - yaw[0]) == turn_sign and abs(yaw[-1] - yaw[0]) < np.radians(100.0 + 45.0)
    assert np.linalg.norm(clip.trans[-1, :2] - path[-1]) < 0.1
    on_spot = walk(body, start, path, rng=5, room_scale=0.0)
    assert spot_turn_fraction(clip) < spot_turn_fraction(on_spot)


def test_the_longest_turn_in_one_go_has_the_known_answer():
    from hoigen.geometry.rotations import heading_rotation, matrix_to_axis_angle
    from hoigen.procedural.locomotion import _longest_turn

    def orient(*legs_deg):
        yaw = np.concatenate([np.linspace(a, b, 40) for a, b in itertools.pairwise(legs_deg)])
        return matrix_to_axis_angle(heading_rotation(np.radians(yaw)))

    # 200 deg, then 15 deg back (a turn back of 10 deg or more ends a turn), then 65 deg on.
    assert np.degrees(_longest_turn(orient(0.0, 200.0, 185.0, 250.0))) == pytest.approx(200.0, abs=1e-6)
    # A 5 deg wobble does not end it: one turn of 250 deg.
    assert np.degrees(_longest_turn(orient(0.0, 200.0, 195.0, 250.0))) == pytest.approx(250.0, abs=1e-6)
    assert np.degrees(_longest_turn(orient(30.0, -90.0, -80.0))) == pytest.approx(120.0, abs=1e-6)
    assert _longest_turn(orient(10.0, 15.0)) == 0.0  # less than the deadband: no turn


@pytest.mark.parametrize("turn_sign", [1.0, -1.0])
def test_a_path_behind_that_curves_on_is_turned_into_the_way_that_does_not_circle(body, turn_sign):
    """A path leaving 175 deg off the facing (a little to one side) and then curving 90 deg further
    the same way: the short way into it at the start (175 deg) would make one turn of 265 deg, most
    of a circle, ending where a 95 deg turn the other way would; the walk turns the other way into
    it (185 deg), then with the path, so no turn in one go goes 90 deg beyond the shortest."""
    from hoigen.metrics.naturalness import turns

    start = standing_state(body, [0.0, 0.0], 0.0)
    h0 = np.radians(175.0) * turn_sign
    out = np.linspace(0.3, 2.0, 4)[:, None] * facing_vector(h0)[None]
    h1 = h0 + np.radians(90.0) * turn_sign
    on = out[-1] + np.linspace(0.5, 2.0, 4)[:, None] * facing_vector(h1)[None]
    path = np.vstack([[0.0, 0.0], out, on])
    clip = walk(body, start, path, end_yaw_rad=float(h1), rng=5)
    assert_quality(body, clip, start)
    assert abs(wrap_angle(final_yaw(clip) - h1)) < np.radians(10.0)
    assert np.linalg.norm(clip.trans[-1, :2] - path[-1]) < 0.1
    assert max(t.excess_deg for t in turns(pelvis_yaw(clip), FPS)) <= 90.0
    yaw = pelvis_yaw(clip)
    assert np.sign(yaw[np.argmax(np.abs(yaw - yaw[0]))] - yaw[0]) == -turn_sign  # the other way first


@pytest.mark.parametrize("wraps", [-1, 1])
def test_an_end_yaw_given_a_full_turn_off_turns_the_short_way(body, wraps):
    """end_yaw + 2 pi k is the same heading: the walk turns by the wrapped angle, not the long way."""
    start = standing_state(body, [0.0, 0.0], 0.0)
    path = np.array([[0.0, 0.0], [0.0, 1.5], [0.0, 3.0]])
    plain = walk(body, start, path, end_yaw_rad=0.3, rng=1)
    wrapped = walk(body, start, path, end_yaw_rad=0.3 + 2 * np.pi * wraps, rng=1)
    np.testing.assert_allclose(wrapped.root_orient, plain.root_orient, atol=1e-6)
    yaw = pelvis_yaw(wrapped)
    assert np.abs(yaw - yaw[0]).max() < np.radians(40.0)
    assert abs(wrap_angle(final_yaw(wrapped) - 0.3)) < np.radians(5.0)


@pytest.mark.parametrize("hold", [False, True])
def test_pelvis_height_is_smooth_while_walking(body, hold):
    start = standing_state(body, [0.0, 0.0], 0.0)
    path = np.stack([np.zeros(7), np.arange(7.0)], 1)
    for seed in (0, 1, 2):
        clip = walk(body, start, path, rng=seed, upper_body_hold=hold)
        acc = pelvis_acc_p95(clip)
        assert acc < MAX_PELVIS_ACC_P95_MPS2, f"seed {seed}: pelvis vertical acceleration p95 {acc:.1f} m/s^2"
        assert_quality(body, clip, start)


def test_the_head_leads_a_turn(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    path = np.array([[0.0, 0.0], [0.0, 1.5], [1.5, 3.0], [3.0, 3.0]])
    clip = walk(body, start, path, rng=2)
    _, G = clip_fk(body, clip)
    head = np.unwrap(heading_yaw_from_root(np.asarray(G)[:, JOINT_INDEX["head"], :3, :3]))
    yaw = pelvis_yaw(clip)
    rate = np.gradient(yaw) * FPS
    turning = rate < -np.radians(25.0)  # the walk turns right
    assert turning.sum() > 10
    lead = head[turning] - yaw[turning]
    assert np.median(lead) < -np.radians(2.0) and lead.min() < -np.radians(5.0), "the head does not look into the turn"


def test_a_carried_mass_leans_the_trunk_back_and_the_load_follows(body):
    start = standing_state(body, [0.0, 0.0], 0.0)
    path = np.stack([np.zeros(5), np.arange(5.0)], 1)
    light = walk(body, start, path, rng=4, upper_body_hold=True)
    heavy = walk(body, start, path, rng=4, upper_body_hold=True, carry_mass_kg=10.0)
    (_, G0), (_, G1) = clip_fk(body, light), clip_fk(body, heavy)
    s3 = JOINT_INDEX["spine3"]
    # Spine3's up axis (body y) tilts back (toward -facing = -world y) by the lean.
    up0, up1 = np.asarray(G0)[-1, s3, :3, 1], np.asarray(G1)[-1, s3, :3, 1]
    tilt = np.arctan2(up1[1], up1[2]) - np.arctan2(up0[1], up0[2])
    np.testing.assert_allclose(tilt, -10.0 * CARRY_LEAN_BACK_RAD_PER_KG, atol=np.radians(0.5))
    # The arms keep their pose relative to spine3 (what the hands hold moves with it).
    for j in ("left_shoulder", "right_elbow", "left_wrist"):
        k = JOINT_INDEX[j] - 1
        np.testing.assert_array_equal(heavy.pose_body[:, 3 * k:3 * k + 3], light.pose_body[:, 3 * k:3 * k + 3])


def test_planned_waypoints_behind_the_person_are_dropped():
    pts = [np.array([0.0, -1.0]), np.array([0.0, 1.0]), np.array([0.0, 2.0])]
    ahead = _ahead_of(np.array([0.1, 0.8]), pts, np.array([0.0, 3.0]))
    assert [tuple(map(float, p)) for p in ahead] == [(0.0, 1.0), (0.0, 2.0)]  # (0, -1) is behind


def test_planned_waypoints_are_all_ahead_of_a_person_off_the_path():
    """A carry path's bend beside the person (who stands off it, where the pick-up left them)
    is still walked through: only a person on the path has passed the points behind them."""
    pts = [np.array([0.0, 1.0]), np.array([1.5, 1.5])]
    ahead = _ahead_of(np.array([0.8, 0.0]), pts, np.array([3.0, 1.0]))  # 0.9 m off the path
    assert [tuple(map(float, p)) for p in ahead] == [(0.0, 1.0), (1.5, 1.5)]


def _arrive(body, monkeypatch=None):
    """Walk from 3 m south of a standing point facing north to it, having to end facing south
    (the object is south of the stand): the walk arrives from in front of it."""
    from hoigen.procedural.sequence import walk_to

    stand, yaw = np.array([0.0, 3.0]), np.pi  # facing -y
    start = standing_state(body, [0.4, 0.0], 0.0)  # facing +y, toward the stand
    pts = with_lead_in(body, start.trans[0, :2], None, stand, yaw)
    return pts, walk_to(body, start, pts, stand, yaw, 1.1, 0), start


def test_a_lead_in_arriving_from_in_front_curves_round_at_walking_pace(body):
    """The walk swings round on the person's side into the lead-in on an arc it walks without
    turning on the spot, and arrives facing the standing heading."""
    stand, yaw = np.array([0.0, 3.0]), np.pi
    lead_in = stand - facing_vector(yaw) * LEAD_IN_M
    pts, clip, start = _arrive(body)
    np.testing.assert_allclose(pts[-1], lead_in)
    # An arc on the person's side (+x), beyond the lead-in, at least LEAD_IN_TURN_RADIUS_M round.
    from hoigen.procedural.sequence import LEAD_IN_TURN_RADIUS_M

    arc = pts[:-1]
    assert len(arc) >= 3 and (arc[:, 0] > lead_in[0] - 1e-9).all() and arc[:, 1].max() > lead_in[1] + 0.3
    assert arc[:, 0].max() > 2 * LEAD_IN_TURN_RADIUS_M - 0.05
    assert_quality(body, clip, start)
    assert spot_turn_fraction(clip) < 0.03
    assert abs(wrap_angle(final_yaw(clip) - yaw)) < np.radians(5.0)
    assert np.linalg.norm(clip.trans[-1, :2] - stand) < 0.1
    # The swing ends nearer the person than it starts: taken for a path the person is on, it was
    # all dropped as passed (the walk then arrived facing the wrong way and turned on the spot).
    assert len(_ahead_of(start.trans[0, :2], list(pts), stand)) == len(pts)
    # Arriving from behind the standing point: just the lead-in.
    straight_in = with_lead_in(body, np.array([0.0, 6.0]), None, stand, yaw)
    np.testing.assert_allclose(straight_in, lead_in[None])


def test_a_short_move_with_a_half_turn_turns_within_its_steps(body, monkeypatch):
    """0.8 m to the side and 160 degrees round: side steps that turn as they go, with no turn on
    the spot after them; folding only 100 degrees into the steps (as before) adds a turn on the
    spot and takes longer, turning on the spot for more frames."""
    from hoigen.procedural import locomotion

    start = standing_state(body, [0.0, 0.0], 0.0)

    def move():
        return walk(body, start, np.array([[0.0, 0.0], [0.8, 0.0]]), end_yaw_rad=np.radians(160.0), rng=1)

    clip = move()
    assert_quality(body, clip, start)
    assert not any(p["name"] == "turn_in_place" for p in clip.phases)
    assert abs(wrap_angle(final_yaw(clip) - np.radians(160.0))) < np.radians(5.0)
    assert np.linalg.norm(clip.trans[-1, :2] - [0.8, 0.0]) < 0.1
    monkeypatch.setattr(locomotion, "SHUFFLE_MAX_TURN_RAD", np.radians(100.0))
    before = move()
    assert any(p["name"] == "turn_in_place" for p in before.phases)
    assert clip.num_frames < 0.8 * before.num_frames
    assert spot_turn_fraction(clip) * clip.num_frames < spot_turn_fraction(before) * before.num_frames


def test_an_end_facing_off_the_arrival_is_turned_into_over_the_last_steps(body):
    """Arriving northward and having to face 86 deg to the left: the last steps turn, no turn on the spot."""
    start = standing_state(body, [0.0, 0.0], 0.0)
    clip = walk(body, start, np.array([[0.0, 0.0], [0.0, 1.5], [0.0, 3.0]]), end_yaw_rad=1.5, rng=0)
    assert_quality(body, clip, start)
    assert not any(p["name"] == "turn_in_place" for p in clip.phases)
    assert spot_turn_fraction(clip) < MAX_SPOT_FRACTION
    assert abs(wrap_angle(final_yaw(clip) - 1.5)) < np.radians(5.0)
    assert np.linalg.norm(clip.trans[-1, :2] - [0.0, 3.0]) < 0.1


def test_a_walk_that_cannot_step_into_its_end_facing_turns_on_the_spot_instead():
    """Corpus sequence 8 of seed 0 arrives ~160 deg off its end facing after an arc: stepping
    that turn into the last footprints left a foot out of reach (the pelvis sank to 0.18 m and
    the knees popped); the walk is redone with the end turn on the spot."""
    from hoigen.data.synth import make_sequence
    from hoigen.metrics.motion import angular_speed_violations, joint_speed_violations

    files, _ = make_sequence(8, 0)
    m = files[0][1]
    assert m.trans[:, 2].min() > 0.6
    assert joint_speed_violations(m.joints.astype(float)) == []
    assert angular_speed_violations(m.pose_body.reshape(len(m.pose_body), -1, 3).astype(float)) == []


def _corpus_naturalness(index: int):
    """The naturalness figures (hoigen.metrics.naturalness, not the generator's own checks) of
    corpus sequence `index` (seed 0)."""
    from hoigen.data.stats import sequence_naturalness
    from hoigen.data.synth import make_sequence

    (_, motion), *_ = make_sequence(index, 0)[0]
    return sequence_naturalness(motion)


def test_a_way_into_the_lead_in_that_loops_is_not_walked(monkeypatch):
    """Corpus sequence 67 (seed 0): 1.4 m to the end of a large table, to stand there facing back
    across the way. The tight swing into the lead-in doubled back twice (18 % of the frames turning
    on the spot at the eighth stop); an arrival arc from where the person stands, the waypoint
    before the stand being too close for one, loops 289 deg. Neither is walked: the walk goes
    straight there and turns at the table, within the bounds of `hoigen eval motion` on turning
    (which the loop breaks)."""
    from hoigen.metrics.bounds import NATURALNESS_BOUNDS
    from hoigen.procedural import sequence

    excess = NATURALNESS_BOUNDS["turn_excess_max_deg"][1]
    nat = _corpus_naturalness(67)
    assert nat.turn_excess_max_deg <= excess
    assert nat.turn_in_place_frame_fraction < NATURALNESS_BOUNDS["turn_in_place_frame_fraction"][1]
    monkeypatch.setattr(sequence, "LEAD_IN_TURN_SLACK_RAD", 10.0)  # no way round is a loop
    # (nor replaced by another for turning too far: way_turn_excess catches that loop too)
    monkeypatch.setattr(sequence, "TURN_EXCESS_PLAN_RAD", 10.0)
    assert _corpus_naturalness(67).turn_excess_max_deg > excess


def test_a_corner_is_walked_in_three_turning_steps_and_a_foot_out_of_reach_in_gentler_ones(monkeypatch):
    """Corpus locomotion sequences (seed 0): a 114 deg corner of the path walked at 30 deg a
    step turned in short shuffling steps nearly on the spot (10.4 % of the frames; seq 78); at 40
    deg it is walked round (under 10 %). Where 40 deg a step leaves a footprint out of the legs'
    reach (seq 157 as it was drawn before folded-back corners were cut: the pelvis sank 66 cm, a
    thigh 15 cm under the floor), that walk is walked again at 30 deg."""
    from hoigen.metrics.bounds import NATURALNESS_BOUNDS
    from hoigen.procedural import locomotion, sequence

    TURN_IN_PLACE_FRACTION_BOUND = NATURALNESS_BOUNDS["turn_in_place_frame_fraction"][1]
    assert _corpus_naturalness(78).turn_in_place_frame_fraction < TURN_IN_PLACE_FRACTION_BOUND
    monkeypatch.setattr(sequence, "without_cusps", lambda here, pts, end, max_turn: pts)  # the path as drawn
    nat = _corpus_naturalness(157)
    assert nat.body_floor_depth_max_m == 0.0 and nat.pelvis_vertical_accel_p95_walking_mps2 < 6.0
    monkeypatch.setattr(locomotion, "GENTLE_TURN_PER_STEP_RAD", locomotion.MAX_TURN_PER_STEP_RAD)
    assert _corpus_naturalness(157).body_floor_depth_max_m > 0.1
    monkeypatch.setattr(locomotion, "MAX_TURN_PER_STEP_RAD", np.radians(30.0))
    assert _corpus_naturalness(78).turn_in_place_frame_fraction > TURN_IN_PLACE_FRACTION_BOUND


def test_an_object_turned_round_is_not_pivoted_on_the_spot(monkeypatch):
    """Corpus seq 57 (seed 0): a large table moved 2.3 m and turned 156 deg. Held from the first
    clear side, its two stands are 0.4 m apart (the table turns about a point beside the person)
    and the carry pivots on the spot (17 % of the frames); another clear side, whose stands are a
    walk apart, is taken instead and the sequence turns within its walks (under the bound)."""
    from hoigen.metrics.bounds import NATURALNESS_BOUNDS
    from hoigen.procedural import sequence

    bound = NATURALNESS_BOUNDS["turn_in_place_frame_fraction"][1]
    assert _corpus_naturalness(57).turn_in_place_frame_fraction < bound
    monkeypatch.setattr(sequence, "PIVOT_TURN_RAD", 10.0)  # never turned round: the first clear side
    assert _corpus_naturalness(57).turn_in_place_frame_fraction > bound


def test_way_turn_excess_counts_a_walks_turns_between_straight_stretches():
    """Three left corners walked one after the other turn 270 deg, 180 beyond the shortest way
    round; a straight leg long enough to hold the heading between them splits the turn in two,
    neither beyond it; the standing start counts as the first heading."""
    from hoigen.procedural.sequence import way_turn_excess

    square = np.array([[0.0, 0.0], [0.0, 1.0], [-1.0, 1.0], [-1.0, 0.0], [0.0, 0.0]])
    assert way_turn_excess(square, None, None, hold_m=10.0) == pytest.approx(np.pi)
    long_leg = np.array([[0.0, 0.0], [0.0, 1.0], [-1.0, 1.0], [-1.0, -3.0], [0.0, -3.0], [0.0, -2.0]])
    assert way_turn_excess(long_leg, None, None, hold_m=2.0) == pytest.approx(0.0)
    assert way_turn_excess(long_leg, None, None, hold_m=10.0) == pytest.approx(2.0 * np.pi)
    # Facing back the way at the start (heading pi), then the square: the first turn adds 180.
    assert way_turn_excess(square, np.pi / 2, None, hold_m=10.0) == pytest.approx(np.pi)
    # A walk turning into its legs on 0.45 m arcs: a 1.2 m leg after a 90 deg turn from standing
    # is no longer straight for 1.2 m, so it does not split the turn.
    assert way_turn_excess(long_leg, 0.0, None, hold_m=3.5, turn_radius_m=0.45) == pytest.approx(2.0 * np.pi)


@pytest.mark.parametrize("index", [
    51,  # a chair carried 3 m north past its put-down stand, to face south there: the shorter
         # arc curls left round the stand's east side, turning 226 deg in one go
    167,  # a box carried west past the north of its stand, to face east: the left curl, 229 deg
])
def test_an_arrival_arc_goes_round_the_way_that_turns_less_from_the_persons_heading(monkeypatch, index):
    """Corpus sequences (seed 0): the shorter of the two arcs into the put-down stand goes round
    the long way from the heading the person carries the object with; the other arc (or one from
    an earlier waypoint) is walked and the turn stays within the bound of `hoigen eval motion`,
    which the shorter one breaks."""
    from hoigen.metrics.bounds import NATURALNESS_BOUNDS
    from hoigen.procedural import sequence

    bound = NATURALNESS_BOUNDS["turn_excess_max_deg"][1]
    assert _corpus_naturalness(index).turn_excess_max_deg <= bound
    monkeypatch.setattr(sequence, "TURN_EXCESS_PLAN_RAD", 10.0)  # the shorter arc, whatever it turns
    assert _corpus_naturalness(index).turn_excess_max_deg > bound


def test_two_turns_that_run_into_each_other_are_walked_tighter(monkeypatch):
    """Corpus sequence 192 (seed 0): the person starts facing south-west, walks 2.5 m east and
    turns north into the stand: 100 deg left to set off, 130 deg left into the stand. Walked on
    the full turning radius the two turns run into one (239 deg, over the bound of `hoigen eval
    motion`); on tighter turns a straight stretch holds the heading between them."""
    from hoigen.metrics.bounds import NATURALNESS_BOUNDS
    from hoigen.procedural import sequence

    bound = NATURALNESS_BOUNDS["turn_excess_max_deg"][1]
    assert _corpus_naturalness(192).turn_excess_max_deg <= bound
    monkeypatch.setattr(sequence, "TIGHT_TURN_ROOM_SCALE", 1.0)
    assert _corpus_naturalness(192).turn_excess_max_deg > bound
