"""The metrics of the paper's interaction and navigation tables on hand-built cases with known
answers (metrics.hand, metrics.interaction, metrics.windows, metrics.baseline frame maps)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from hoigen.conventions import ANKLE, FOOT, JOINT_NAMES
from hoigen.metrics.baseline import phase_aligned_map, same_clock_map
from hoigen.metrics.hand import (
    CapsuleHand,
    SurfaceDistance,
    contact_coverage,
    mesh_intersection_volume_m3,
    point_triangle_distance,
    to_manifold,
)
from hoigen.metrics.interaction import (
    floor_penetration,
    object_position_error,
    object_rotation_error,
    support_penetration,
    unheld_motion_frames,
    waypoint_error_xy,
)
from hoigen.metrics.windows import BODY_JOINTS, Tracks, window_figures


def _rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _standing_joints(T: int, foot_z: float = 0.0) -> np.ndarray:
    """(T, 22, 3): every joint 1 m up, the 4 foot joints at `foot_z`, nothing moving."""
    j = np.zeros((T, BODY_JOINTS, 3))
    j[..., 2] = 1.0
    for idx in (ANKLE["left"], ANKLE["right"], FOOT["left"], FOOT["right"]):
        j[:, idx, 2] = foot_z
    return j


# --- feet ---------------------------------------------------------------------------------------


def test_a_sliding_toe_on_the_floor_gives_the_chois_score_and_h_feet_zero():
    T = 31
    j = _standing_joints(T)
    j[:, FOOT["left"], 0] = 0.01 * np.arange(T)  # slides 1 cm per frame at the floor (weight 2 - 2^0 = 1)
    tracks = Tracks(trans=j[:, 0], joints=j)
    fig = window_figures(tracks, np.arange(T), tracks, np.arange(T))
    # sum of 30 steps of 1 cm / T * 1000, averaged over the 4 foot joints (3 of them still)
    assert fig["FS"] == pytest.approx(30 * 0.01 / T * 1000 / 4)
    assert fig["H_feet"] == pytest.approx(0.0)
    assert fig["MPJPE"] == pytest.approx(0.0) and fig["T_xy"] == pytest.approx(0.0)


def test_feet_above_the_thresholds_do_not_slide_and_h_feet_is_their_height_in_cm():
    T = 31
    j = _standing_joints(T, foot_z=0.09)  # above both H_ankle 8 cm and H_toe 4 cm
    j[:, FOOT["left"], 0] = 0.01 * np.arange(T)
    tracks = Tracks(trans=j[:, 0], joints=j)
    fig = window_figures(tracks, np.arange(T), tracks, np.arange(T), with_reference=False)
    assert fig["FS"] == pytest.approx(0.0)
    assert fig["H_feet"] == pytest.approx(9.0)
    assert "MPJPE" not in fig and "T_xy" not in fig


def test_mpjpe_and_t_xy_of_a_shifted_body_in_cm():
    T = 120
    ref = _standing_joints(T)
    pred = ref + np.array([0.03, 0.04, 0.0])  # 5 cm sideways
    fig = window_figures(Tracks(pred[:, 0], pred), np.arange(T), Tracks(ref[:, 0], ref), np.arange(T))
    assert fig["MPJPE"] == pytest.approx(5.0)
    assert fig["T_xy"] == pytest.approx(5.0)


def test_t_xy_uses_the_waypoint_frames_only():
    ref = np.zeros((120, 3))
    pred = np.zeros((120, 3))
    pred[[29, 59, 89, 119], 0] = [0.01, 0.02, 0.03, 0.04]
    pred[10] = 5.0  # off the waypoints: not counted
    assert waypoint_error_xy(pred, ref) == pytest.approx(0.025)


# --- object pose --------------------------------------------------------------------------------


@pytest.mark.parametrize("deg", [0.0, 30.0, 90.0, 180.0])
def test_o_obj_of_a_rotation_of_known_angle(deg):
    R_ref = np.repeat(np.eye(3)[None], 5, 0)
    R = np.repeat(_rot_z(deg)[None], 5, 0)
    assert object_rotation_error(R, R_ref) == pytest.approx(2 * math.sqrt(2) * math.sin(math.radians(deg) / 2))
    if deg == 90.0:
        assert object_rotation_error(R, R_ref) == pytest.approx(2.0)


def test_t_obj_is_the_mean_centre_distance():
    a = np.zeros((4, 3))
    b = np.array([[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.3], [0, 0, 0]])
    assert object_position_error(a, b) == pytest.approx(0.15)


# --- contact scores --------------------------------------------------------------------------------


def _contact_tracks(labels_either: np.ndarray) -> Tracks:
    T = len(labels_either)
    j = _standing_joints(T)
    labels = np.stack([labels_either, np.zeros(T, bool)], 1)
    still = np.zeros((T, 3))
    return Tracks(trans=j[:, 0], joints=j, labels=labels, cc=np.where(labels, 0.05, np.nan),
                  iv_cm3=np.where(labels, 2.0, np.nan), centres=still, rot=np.repeat(np.eye(3)[None], T, 0),
                  object_trans=still, floor_cm=np.zeros(T), support_cm=np.zeros(T))


def test_a_contact_sequence_with_known_precision_and_recall():
    pred = np.zeros(10, bool)
    pred[0:5] = True  # 5 frames predicted
    ref = np.zeros(10, bool)
    ref[0:3] = True
    ref[6:10] = True  # 7 frames of contact
    fig = window_figures(_contact_tracks(pred), np.arange(10), _contact_tracks(ref), np.arange(10))
    # 3 true positives, 2 false positives, 4 misses
    assert fig["C_prec"] == pytest.approx(3 / 5)
    assert fig["C_rec"] == pytest.approx(3 / 7)
    assert fig["C_F1"] == pytest.approx(0.5)
    assert fig["CC"] == pytest.approx(5.0) and fig["IV"] == pytest.approx(2.0)  # over the contact frames only


def test_contact_scores_are_undefined_not_zero_without_any_contact():
    none = np.zeros(10, bool)
    fig = window_figures(_contact_tracks(none), np.arange(10), _contact_tracks(none), np.arange(10))
    assert all(math.isnan(fig[k]) for k in ("C_prec", "C_rec", "C_F1", "CC", "IV"))


# --- contact coverage and intersection volume ------------------------------------------------


def _plate() -> trimesh.Trimesh:
    """A 1 m x 1 m x 0.1 m plate with its top face at z = 0.05."""
    return trimesh.creation.box((1.0, 1.0, 0.1))


def test_a_hand_1mm_off_a_plane_is_covered_and_5mm_off_is_not():
    sd = SurfaceDistance(_plate())
    xy = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 10), np.linspace(-0.1, 0.1, 10)), -1).reshape(-1, 2)
    top = 0.05
    off_1mm = np.column_stack([xy, np.full(len(xy), top + 0.001)])
    in_1mm = np.column_stack([xy, np.full(len(xy), top - 0.001)])
    off_5mm = np.column_stack([xy, np.full(len(xy), top + 0.005)])
    assert contact_coverage(off_1mm[None], sd)[0] == pytest.approx(1.0)
    assert contact_coverage(in_1mm[None], sd)[0] == pytest.approx(1.0)  # -2 mm ... +2 mm
    assert contact_coverage(off_5mm[None], sd)[0] == pytest.approx(0.0)
    half = np.concatenate([off_1mm[:50], off_5mm[50:]])
    assert contact_coverage(half[None], sd)[0] == pytest.approx(0.5)
    assert sd.any_within(off_5mm[None], 0.01)[0] and not sd.any_within(off_5mm[None] + [0, 0, 0.01], 0.01)[0]


def test_surface_distance_matches_trimesh():
    mesh = trimesh.creation.cylinder(radius=0.1, height=0.4, sections=16)
    sd = SurfaceDistance(mesh)
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.15, 0.15, (3000, 3)) * [1, 1, 2]
    d = sd(p, 0.03)
    _, ref, _ = trimesh.proximity.closest_point(mesh, p)
    near = ref < 0.03
    np.testing.assert_allclose(d[near], ref[near], atol=1e-6)  # trimesh itself is good to ~1e-7
    assert np.isinf(d[~near]).all()


def test_point_triangle_distance_in_every_voronoi_region():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    cases = {(0.2, 0.2, 0.5): 0.5, (-1.0, -1.0, 0.0): math.sqrt(2), (2.0, 0.0, 0.0): 1.0, (0.5, -1.0, 0.0): 1.0,
             (1.0, 1.0, 0.0): math.sqrt(2) / 2, (-0.5, 0.5, 0.0): 0.5, (0.0, 3.0, 4.0): math.sqrt(4 + 16)}
    p = np.array(list(cases))
    n = len(p)
    d = point_triangle_distance(p, np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.tile(c, (n, 1)))
    np.testing.assert_allclose(d, list(cases.values()))


def test_two_unit_cubes_overlapping_by_a_tenth_of_a_metre():
    a = trimesh.creation.box((1.0, 1.0, 1.0))
    b = trimesh.creation.box((1.0, 1.0, 1.0))
    b.apply_translation((0.9, 0.0, 0.0))
    assert mesh_intersection_volume_m3(a, b) == pytest.approx(0.1, rel=1e-5)
    b.apply_translation((0.2, 0.0, 0.0))  # now apart
    assert mesh_intersection_volume_m3(a, b) == pytest.approx(0.0, abs=1e-9)


def test_a_capsule_fully_inside_a_box_counts_its_whole_volume_and_half_inside_half():
    r, length = 0.01, 0.08
    hand = CapsuleHand(np.array([r]), np.array([length]))
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    solid, bounds = to_manifold(box), np.asarray(box.bounds)
    full = math.pi * r * r * length + 4 / 3 * math.pi * r ** 3
    inside = hand.intersection_volume_m3(np.array([[0.0, 0, 0]]), np.array([[length, 0, 0]]), solid, bounds)
    assert inside == pytest.approx(full, rel=0.02)  # 24-gon tessellation: within 2 %
    # lying along the top face, its axis on the face: half of it inside
    half = hand.intersection_volume_m3(np.array([[0.0, 0, 0.5]]), np.array([[length, 0, 0.5]]), solid, bounds)
    assert half == pytest.approx(full / 2, rel=0.02)
    apart = hand.intersection_volume_m3(np.array([[0.0, 0, 0.6]]), np.array([[length, 0, 0.6]]), solid, bounds)
    assert apart == 0.0


# --- object against the scene -------------------------------------------------------------------


def test_objects_moving_without_a_hand_are_found_frame_by_frame():
    T = 12
    trans = np.zeros((T, 3))
    trans[5:, 0] = 0.1 * np.arange(1, T - 4)  # moves at every step from 4->5 on
    rot = np.repeat(np.eye(3)[None], T, 0)
    held = np.zeros(T, bool)
    held[4:9] = True  # held 4..8
    # steps t-1 -> t with no hand at t-1 nor t: 10, 11
    np.testing.assert_array_equal(unheld_motion_frames(trans, rot, held), [10, 11])
    # a pure turn counts as moving too
    rot2 = np.stack([_rot_z(5.0 * max(0, t - 9)) for t in range(T)])
    np.testing.assert_array_equal(unheld_motion_frames(np.zeros((T, 3)), rot2, held), [10, 11])


def test_an_object_sunk_into_the_floor_and_into_a_table():
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    box.apply_translation((0, 0, 0.2))  # object frame: bottom centre at the origin
    trans = np.array([[0.0, 0, 0.0], [0.0, 0, -0.02], [0.0, 0, 0.5]])
    rot = np.repeat(np.eye(3)[None], 3, 0)
    np.testing.assert_allclose(floor_penetration(box.vertices, trans, rot), [0.0, 0.02, 0.0], atol=1e-12)
    table = trimesh.creation.box((1.0, 1.0, 0.05))
    table.apply_translation((0, 0, 0.725))  # top at 0.75
    on_table = np.array([[0.0, 0, 0.75], [0.0, 0, 0.72], [3.0, 0, 0.72]])
    depth = support_penetration(to_manifold(box), on_table, rot, to_manifold(table))
    np.testing.assert_allclose(depth, [0.0, 0.03, 0.0], atol=1e-6)


# --- frame maps of the procedural re-run ------------------------------------------------------


def test_same_clock_holds_the_last_frame_of_a_shorter_rerun():
    np.testing.assert_array_equal(same_clock_map(6, 4), [0, 1, 2, 3, 3, 3])


def test_phase_alignment_maps_each_shared_phase_start_onto_the_other():
    gt = [{"name": "walk", "frames": [0, 100]}, {"name": "reach", "frames": [100, 140]},
          {"name": "carry", "frames": [140, 300]}]
    rerun = [{"name": "walk", "frames": [0, 50]}, {"name": "reach", "frames": [50, 90]},
             {"name": "carry", "frames": [90, 150]}, {"name": "extra", "frames": [150, 151]}]
    m = phase_aligned_map(gt, 301, rerun, 151)
    assert m[0] == 0 and m[100] == 50 and m[140] == 90 and m[300] == 150
    assert m[50] == 25  # halfway through the walk on both
    assert np.all(np.diff(m) >= 0)


def test_body_joint_count_is_the_smplx_body():
    assert JOINT_NAMES[BODY_JOINTS - 1] == "right_wrist"


# --- a whole sequence: a box under a standing person's right hand ------------------------------


def _hand_over_box(gap_m: float):
    """A 2-frame Sequence of the default body standing, a 20 cm box whose top lies `gap_m` below
    the lowest point of the right hand (negative: the hand is that deep inside)."""
    from hoigen.body.hand import hand_points, hand_points_world
    from hoigen.body.skeleton import default_body
    from hoigen.data.sequence import Sequence
    from hoigen.procedural.posture import standing_state

    body = default_body()
    clip = standing_state(body, np.array([0.0, 0.0]), 0.0)
    rep = lambda a: np.repeat(np.asarray(a, float), 2, axis=0)
    trans, root, pb, ph = rep(clip.trans), rep(clip.root_orient), rep(clip.pose_body), rep(clip.pose_hand)
    joints, G = body.fk(trans, root, pb, ph)
    pts = hand_points_world(hand_points(body, "right"), np.asarray(joints), np.asarray(G))[0]
    low = pts[np.argmin(pts[:, 2])]
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    box.apply_translation((0, 0, 0.1))  # object frame: bottom centre at the origin
    obj_t = np.repeat(np.array([[low[0], low[1], low[2] - gap_m - 0.2]]), 2, 0)
    seq = Sequence(name="hand_over_box", trans=trans, root_orient=root, pose_body=pb, pose_hand=ph,
                   joints=np.asarray(joints), contacts=np.zeros((2, 4)), object_name="box", object_mesh=box,
                   object_trans=obj_t, object_rot=np.repeat(np.eye(3)[None], 2, 0), body=body.proportions)
    return seq, body


@pytest.mark.parametrize("gap_m, touching, inside", [(0.03, False, False), (0.005, True, False),
                                                     (-0.01, True, True)])
def test_sequence_tracks_of_a_hand_near_and_into_a_box(gap_m, touching, inside):
    from hoigen.metrics.windows import sequence_tracks

    seq, body = _hand_over_box(gap_m)
    tr = sequence_tracks(seq, body)
    assert tr.labels[:, 1].all() == touching and not tr.labels[:, 0].any()  # the right hand only
    if touching:
        assert np.all(tr.iv_cm3[:, 1] > 0) == inside
        if not inside:
            np.testing.assert_array_equal(tr.iv_cm3[:, 1], 0.0)
    else:
        assert np.isnan(tr.cc).all() and np.isnan(tr.iv_cm3).all()
    np.testing.assert_allclose(tr.floor_cm, 0.0)
