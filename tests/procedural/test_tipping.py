"""A large table is not held level by one side (its weight would need ~200 N m at the hands): it
is tipped about its far side's bottom edge, which stays on the floor, and pushed along. Checked
on the posed mesh and the hands' joints, with the hand load of metrics.naturalness (which the
generator does not use)."""

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.conventions import GRAVITY, JOINT_INDEX, WRIST
from hoigen.metrics.naturalness import carry_hand_load
from hoigen.procedural import sequence as S
from hoigen.procedural.interaction import TIP_RISE_M, plan_grasp, tip_for
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.procedural.sequence import ObjectInfo, interaction_sequence
from hoigen.scene import object_geometry
from hoigen.scene.schema import parse_scene

G = float(-GRAVITY[2])


@pytest.fixture(scope="module")
def body():
    return default_body()


def _room_with(folder, name: str, category: str, yaw: float):
    """A 7 x 5 m room with one object at (2.2, 2.5): (scene, ObjectInfo)."""
    scene = parse_scene({"name": "tipping", "room": {"size": [7.0, 5.0]}, "human": {"position": [0.5, 2.5], "yaw": 0},
                         "objects": [{"name": name, "category": category, "position": [2.2, 2.5, 0.0],
                                      "yaw": yaw}]}, folder)
    return scene, ObjectInfo.from_geometry(object_geometry(scene, name))


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    return _room_with(tmp_path_factory.mktemp("scene"), "table", "large_table", 0)


def _carry(body, scene, obj, monkeypatch=None):
    """The table carried 2.5 m along x: (clip, carry frames)."""
    res = interaction_sequence(body, standing_state(body, np.array([0.6, 2.5]), 0.0), obj, np.array([2.2, 2.5, 0.0]),
                               0.0, np.array([4.7, 2.5, 0.0]), 0.0, rng=np.random.default_rng(0),
                               room=scene.room.outline())
    phase = next(p for p in res.clip.phases if p["name"] == "carry")
    return res.clip, np.arange(phase["start"], phase["end"])


def _loads(body, clip, frames, obj):
    """Per carrying frame: the posed mesh's lowest and near-side bottom heights, and the hands'
    (force, torque) by metrics.naturalness.carry_hand_load."""
    joints, _ = clip_fk(body, clip)
    t, R = clip.objects["table"]
    v = np.asarray(obj.mesh.vertices, float)
    com = np.asarray(obj.mesh.center_mass if obj.mesh.is_volume else obj.mesh.bounds.mean(axis=0), float)
    low, force, torque = [], [], []
    for f in frames:
        pts = v @ R[f].T + t[f]
        low.append(pts[:, 2].min())
        grip = 0.5 * (joints[f, WRIST["left"]] + joints[f, WRIST["right"]])
        support = pts[pts[:, 2] <= pts[:, 2].min() + 0.01]
        F, M = carry_hand_load(obj.mass_kg * G, t[f] + R[f] @ com, grip, support if pts[:, 2].min() < 0.01 else None)
        force.append(F)
        torque.append(M)
    return np.array(low), np.array(force), np.array(torque)


def test_only_heavy_things_held_far_from_their_centre_standing_on_the_floor_are_tipped(body, table):
    _, obj = table
    g = plan_grasp(body, obj.mesh, obj.size, "large_table", np.array([-1.0, 0.0]))
    tip = tip_for(body, obj.mesh, g, np.zeros(3), obj.mass_kg, 0.0)
    assert tip is not None and 0.4 < tip.load < 0.6  # about half the weight on the hands
    assert tip_for(body, obj.mesh, g, np.zeros(3), 3.0, 0.0) is None  # a light one is carried (not flat)
    assert tip_for(body, obj.mesh, g, np.zeros(3), obj.mass_kg, 0.75) is None  # onto a top: carried


def test_a_large_table_is_pushed_tipped_on_its_far_edge_not_held_level_by_one_side(monkeypatch, body, table):
    """Carrying, the table's lowest point stays on the floor (its far legs slide) and its near
    side is up by TIP_RISE_M or more; the hands carry about half its weight and no moment, and
    it ends exactly at its goal. Control: with tipping left out the same carry holds it level,
    clear of the floor, at over 100 N m."""
    scene, obj = table
    clip, frames = _carry(body, scene, obj)
    low, force, torque = _loads(body, clip, frames, obj)
    assert np.abs(low).max() < 1e-3
    t, R = clip.objects["table"]
    v = np.asarray(obj.mesh.vertices, float)
    near = [(v @ R[f].T + t[f])[:, 2].max() - (v @ R[f].T + t[f])[:, 2].min() for f in frames]
    assert min(near) > float(obj.size[2]) + 0.5 * TIP_RISE_M  # tipped: taller than level
    W = obj.mass_kg * G
    assert torque.max() < 1.0, torque.max()
    assert 0.35 * W < force.min() and force.max() < 0.65 * W, (force.min() / W, force.max() / W)
    np.testing.assert_allclose(t[-1], [4.7, 2.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(R[-1], np.eye(3), atol=1e-6)

    monkeypatch.setattr(S, "tip_for", lambda *a, **k: None)
    clip0, frames0 = _carry(body, scene, obj)
    low0, force0, torque0 = _loads(body, clip0, frames0, obj)
    assert low0.min() > 0.05 and torque0.max() > 100.0


@pytest.fixture(scope="module")
def mat(tmp_path_factory):
    """A 1.83 m yoga mat lying with its length along x, to be dragged 2.5 m along x."""
    return _room_with(tmp_path_factory.mktemp("scene"), "mat", "yoga_mat", 90)


def _trunk_pitch_deg(body, clip, frames):
    """Per frame: the pelvis-to-neck line's angle from the vertical (degrees)."""
    joints, _ = clip_fk(body, clip)
    up = joints[frames, JOINT_INDEX["neck"]] - joints[frames, JOINT_INDEX["pelvis"]]
    return np.degrees(np.arccos(up[:, 2] / np.linalg.norm(up, axis=1)))


def test_a_long_flat_thing_held_by_its_near_end_is_tipped_but_a_short_one_is_not(body, mat):
    """A yoga mat weighs 1.5 kg (12 N m held level by its end: under TIP_MIN_TORQUE_NM), but its
    centre lies 0.8 m beyond the hands (TIP_MIN_LEVER_M): it is dragged on its far end. A mat half
    as long (centre 0.35 m beyond the hands) is carried, and so is a 3 kg table 1.6 m long (not
    flat: lifted by one end at 22 N m)."""
    _, obj = mat
    end = plan_grasp(body, obj.mesh, obj.size, "yoga_mat", np.array([0.0, -1.0]))  # by its near end
    assert abs(np.mean([h.wrist_t[1] for h in end.hands]) + 0.8) < 0.1
    tip = tip_for(body, obj.mesh, end, np.zeros(3), obj.mass_kg, 0.0)
    assert tip is not None and 0.4 < tip.load < 0.6
    np.testing.assert_allclose(tip.point[:2], [0.0, 0.915], atol=1e-6)  # about its far end
    short = trimesh.creation.box((0.61, 0.9, 0.006))
    short.apply_translation([0.0, 0.0, 0.003])
    g = plan_grasp(body, short, np.array([0.61, 0.9, 0.006]), "yoga_mat", np.array([0.0, -1.0]))
    assert tip_for(body, short, g, np.zeros(3), obj.mass_kg, 0.0) is None


@pytest.mark.parametrize("name", ["mat", "table"])
def test_a_tipped_thing_is_drawn_in_so_the_walk_is_upright(request, body, name):
    """Tipping swings the hands toward the far edge (a 1.8 m mat's near end goes ~25 cm out); the
    object is drawn in by where the hands end up, so the trunk stays upright while it is walked
    along (drawn in by where they started, the mat's walk stooped 40 degrees and more)."""
    scene, obj = request.getfixturevalue(name)
    res = interaction_sequence(body, standing_state(body, np.array([0.6, 2.5]), 0.0), obj, np.array([2.2, 2.5, 0.0]),
                               float(np.radians(90.0)) if name == "mat" else 0.0, np.array([4.7, 2.5, 0.0]),
                               float(np.radians(90.0)) if name == "mat" else 0.0, rng=np.random.default_rng(0),
                               room=scene.room.outline())
    phase = next(p for p in res.clip.phases if p["name"] == "carry")
    frames = np.arange(phase["start"], phase["end"])
    t, _ = res.clip.objects[name]
    assert t[frames, 0].max() - t[frames, 0].min() > 1.0  # it went along
    assert np.median(_trunk_pitch_deg(body, res.clip, frames)) < 25.0
