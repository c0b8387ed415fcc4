"""Hands that hold nothing, and hands placed on thin parts, on cases built so that the naive way
fails: a hanging hand in a tabletop's edge, fingers curled past a monitor's thin panel, a palm
coming in to a tripod's column through one of its legs. Depths and gaps are measured with
trimesh's own signed distance, not with the generator's SDF."""

import numpy as np
import pytest
import trimesh

from hoigen.body.hand import hand_model, hand_points_from_angles
from hoigen.body.skeleton import default_body
from hoigen.clip import Clip
from hoigen.conventions import FINGER_NAMES, JOINTS_PER_FINGER
from hoigen.procedural import free_arms as FA
from hoigen.procedural import interaction as I
from hoigen.procedural.clearance import Furniture
from hoigen.procedural.interaction import _steps, arm_joints, plan_grasp
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.scene.catalog import CATEGORIES, catalog_mesh
from hoigen.scene.mesh import MeshSDF


@pytest.fixture(scope="module")
def body():
    return default_body()


def _inside(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """Signed distance (> 0 inside) of points (..., 3) to a mesh, by trimesh."""
    pts = np.asarray(pts, float)
    return trimesh.proximity.signed_distance(mesh, pts.reshape(-1, 3)).reshape(pts.shape[:-1])


def _hand_depth(body, clip: Clip, side: str, mesh: trimesh.Trimesh) -> np.ndarray:
    """Per frame (T,) the deepest point of one side's forearm, hand and finger capsules (axis
    samples plus radius) inside `mesh` (world), by trimesh."""
    joints, G = clip_fk(body, clip)
    start, end = body.capsules.world(joints, G)
    names = body.capsules.names
    keep = np.array([n.startswith(side) and not n.endswith(("upper_arm", "collar", "thigh", "shank", "heel",
                                                              "sole", "toes")) for n in names])
    r = body.capsules.radius.numpy().astype(float)[keep]
    w = np.linspace(0.0, 1.0, 7)[:, None, None]
    pts = start[:, keep][:, None] + (end[:, keep] - start[:, keep])[:, None] * w[None]  # (T, 7, C, 3)
    return (_inside(mesh, pts) + r[None, None]).reshape(len(pts), -1).max(axis=1)


def _standing(body, T: int):
    """A person standing still at the origin facing +y for T frames: the clip, and the first
    frame's FK joints and capsule ends."""
    c = standing_state(body, np.zeros(2), 0.0)
    clip = Clip(np.repeat(c.trans, T, 0), np.repeat(c.root_orient, T, 0), np.repeat(c.pose_body, T, 0),
                np.repeat(c.pose_hand, T, 0), np.repeat(c.contacts, T, 0))
    joints, G = clip_fk(body, c)
    start, end = body.capsules.world(joints, G)
    return clip, joints, start, end


def test_a_hand_hanging_into_a_tabletop_edge_is_drawn_out_of_it(body):
    """A person standing with the right hand's fingers 3 cm into the edge of a thin tabletop
    beside them: from the second frame on the hand is drawn out (up, the only short way out:
    the top reaches 60 cm further to the side and 30 cm to the front and back), the rest of the
    body and the first frame stay as they were, and the arm turns no faster than allowed."""
    T = 40
    clip, joints, start, end = _standing(body, T)
    i = body.capsules.index("right_middle3")
    tip = np.asarray(end[0, i], float)
    out = np.sign(tip[0])  # the right side of a person facing +y
    # a 4 cm top whose edge is 3 cm past the fingertip's outer surface, centred on its height
    r = float(body.capsules.radius[i])
    edge = tip[0] + out * (r - 0.03)
    top = trimesh.creation.box((0.6, 0.6, 0.04))
    top.apply_translation((edge + out * 0.3, tip[1], tip[2]))
    before = _hand_depth(body, clip, "right", top)
    assert before.min() > 0.025  # in it on every frame
    furniture = Furniture().plus("table", top, MeshSDF(top), np.zeros(3), 0.0)
    mended = FA.keep_free_arms_out(body, clip, furniture)
    after = _hand_depth(body, mended, "right", top)
    assert after[FA.FREE_ARM_HOLD_FADE_FRAMES + 2:].max() <= 0.01
    np.testing.assert_array_equal(mended.pose_body[0], clip.pose_body[0])
    rest = [j for j in range(1, 22) if j not in arm_joints(["right"])]  # the left arm included
    for j in rest:
        np.testing.assert_array_equal(mended.pose_body[:, 3 * (j - 1):3 * j], clip.pose_body[:, 3 * (j - 1):3 * j])
    assert _steps(mended.pose_body, arm_joints(["right"])).max() <= FA.FREE_ARM_MAX_STEP_RAD + 1e-9
    # held frames stay exactly as planned
    held = FA.keep_free_arms_out(body, clip, furniture, {"right": (0, T)})
    np.testing.assert_array_equal(held.pose_body, clip.pose_body)


def _tip_gaps(body, hg, mesh) -> np.ndarray:
    """(5,) gap of each fingertip (its last phalanx's closest surface point) to the mesh, by
    trimesh (> 0 outside)."""
    model = hand_model(body, hg.side)
    angles = (np.asarray(hg.pose, float).reshape(15, 3) * model.axes).sum(-1)
    pts = hand_points_from_angles(model, angles, hg.wrist_R, hg.wrist_t)
    d = -_inside(mesh, pts)
    return np.array([d[model.point_joint == 1 + JOINTS_PER_FINGER * (k + 1) - 1].min()
                     for k in range(len(FINGER_NAMES))])


def test_a_monitor_is_held_where_the_fingertips_touch_it(body, monkeypatch):
    """A monitor reached from its screen side: hands on the thin panel's edges curl their
    fingers past the panel into the air (the naive first placement: the closest three
    fingertips over 1 cm off on average); the grasp taken has them on the object."""
    size = CATEGORIES["monitor"].default_size
    mesh = catalog_mesh("monitor", size)
    toward = np.array([0.0, 1.0])  # the screen faces +y
    g = plan_grasp(body, mesh, size, "monitor", toward)
    for hg in g.hands:
        assert np.sort(_tip_gaps(body, hg, mesh))[:3].mean() <= 0.006
    monkeypatch.setattr(I, "FINGERTIP_GAP_M", np.inf)
    naive = plan_grasp(body, mesh, size, "monitor", toward)
    # (beyond the 1 cm bound of `hoigen eval motion`)
    assert max(np.sort(_tip_gaps(body, hg, mesh))[:3].mean() for hg in naive.hands) > 0.01


def _way_in_depth(body, hg, mesh) -> float:
    """How deep (trimesh) the open palm goes into the object on its straight way in along the
    grasp's normal, from 14 cm out to 1 cm out."""
    model = hand_model(body, hg.side)
    palm = hand_points_from_angles(model, np.zeros(15), hg.wrist_R, hg.wrist_t)[model.point_joint == 0][::3]
    way = palm[None] + np.asarray(hg.normal)[None, None] * np.linspace(0.01, 0.14, 14)[:, None, None]
    return float(_inside(mesh, way).max())


def test_a_tripod_is_held_where_the_palm_comes_in_clear_of_its_legs(body, monkeypatch):
    """A tripod approached from every side (45 degrees apart): where the naive hold (the palm
    turn and height first tried) brings the palm in through a leg beside the column, another
    height or turn is taken; the palm's way in stays out of every leg."""
    size = CATEGORIES["tripod"].default_size
    mesh = catalog_mesh("tripod", size)
    sdf = MeshSDF(mesh)
    towards = [np.array([np.cos(a), np.sin(a)]) for a in np.radians(np.arange(0, 360, 45))]

    def worst() -> float:  # (the right hand; the left one's choice is its mirror image)
        return max(_way_in_depth(body, plan_grasp(body, mesh, size, "tripod", t, side="right", sdf=sdf).hands[0],
                                 mesh) for t in towards)

    assert worst() <= 0.006
    monkeypatch.setattr(I, "POLE_APPROACH_PENETRATION_M", np.inf)
    monkeypatch.setattr(I, "POLE_PALM_TURN_EXTRA_DEG", ())
    assert worst() > 0.008


def test_a_hand_hanging_into_a_cabinet_side_is_drawn_in_toward_the_body(body, monkeypatch):
    """A person standing beside a tall cabinet with the right hand's fingers 3 cm into its side
    (the cabinet reaches 60 cm to the front and back and 40 cm above the hand: no short way out
    back, out or up): the hand is drawn in toward the body, no nearer to the pelvis than
    allowed. Without the inward ways it stays in."""
    T = 40
    clip, joints, start, end = _standing(body, T)
    names = body.capsules.names
    hand = [k for k, n in enumerate(names) if n.startswith("right") and not n.endswith(("upper_arm", "collar"))
            and not any(leg in n for leg in ("thigh", "shank", "heel", "sole", "toes"))]
    wrist = np.asarray(joints[0, FA.WRIST["right"]], float)
    out = np.sign(wrist[0])  # the right side of a person facing +y
    r = body.capsules.radius.numpy().astype(float)[hand]
    ends = np.concatenate([np.asarray(start[0, hand], float), np.asarray(end[0, hand], float)])
    side_x = out * float((out * ends[:, 0] + np.tile(r, 2)).max() - 0.03)  # 3 cm inside the hand's outer surface
    top_z = float(wrist[2]) + 0.4
    cab = trimesh.creation.box((0.5, 1.2, top_z))
    cab.apply_translation((side_x + out * 0.25, wrist[1], top_z / 2))
    furniture = Furniture().plus("cabinet", cab, MeshSDF(cab), np.zeros(3), 0.0)
    assert _hand_depth(body, clip, "right", cab).min() > 0.025
    mended = FA.keep_free_arms_out(body, clip, furniture)
    after = _hand_depth(body, mended, "right", cab)
    assert after[FA.FREE_ARM_HOLD_FADE_FRAMES + 2:].max() <= 0.01
    mj, _ = clip_fk(body, mended)
    lateral = (np.asarray(mj)[:, FA.WRIST["right"], 0] - mended.trans[:, 0]) * out
    # (the limit is on the planned move; the arm's IK lands within a centimetre of it)
    assert lateral.min() >= FA.FREE_ARM_MIN_LATERAL_M * body.height_m / FA.REFERENCE_HEIGHT_M - 0.01
    assert _steps(mended.pose_body, arm_joints(["right"])).max() <= FA.FREE_ARM_MAX_STEP_RAD + 1e-9
    # the control: only the ways back, out and up
    plain = FA._ways_out
    monkeypatch.setattr(FA, "_ways_out", lambda ro, side: (plain(ro, side)[0][:6], plain(ro, side)[1]))
    stuck = FA.keep_free_arms_out(body, clip, furniture)
    assert _hand_depth(body, stuck, "right", cab)[FA.FREE_ARM_HOLD_FADE_FRAMES + 2:].max() > 0.02
