"""The arms and upper body keep out of the object they reach for, on objects built so that the
naive way fails: a table whose apron under the top is the first place to hold (the forearm rises
through the top's edge), a chair reached from behind its backrest (the head comes over it), and
a wide box on the floor (IK started from hanging arms folds the elbows in between the body and
the box). Depths are checked with trimesh's own signed distance, not with the generator's SDF."""

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.conventions import JOINT_INDEX
from hoigen.geometry.rotations import rot_z
from hoigen.procedural import interaction as I
from hoigen.procedural.interaction import Manipulation, plan_grasp, stand_for_grasp
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.scene.catalog import CATEGORIES, catalog_mesh
from hoigen.scene.mesh import MeshSDF


@pytest.fixture(scope="module")
def body():
    return default_body()


def _mesh(category: str, size=None) -> trimesh.Trimesh:
    return catalog_mesh(category, size)


def _inside(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """Signed distance (> 0 inside) of points to a mesh, by trimesh."""
    return trimesh.proximity.signed_distance(mesh, np.asarray(pts, float).reshape(-1, 3))


def test_forearm_depth_has_the_known_answer(body):
    slab = trimesh.creation.box((1.0, 1.0, 0.10))
    slab.apply_translation((0.0, 0.0, 0.75))  # a thick top 0.70 - 0.80 m
    sdf = MeshSDF(slab)
    R = I.wrist_rotation("right", np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, -0.3]))
    length, radius = I._forearm(body, "right")
    under = I.forearm_depth(body, "right", R, np.array([0.3, 0.40, 0.6]), sdf)  # wrist under the top
    # The elbow above the wrist is through the top: a sample of the axis is >= 2.5 cm inside it.
    assert under > I.FOREARM_AXIS_RADIUS_M + 0.025 - 1e-9 and under > I.FOREARM_CLEARANCE_M
    beside = I.forearm_depth(body, "right", R, np.array([0.3, 0.55, 0.6]), sdf)  # 5 cm outside it
    assert beside < 0.0
    far = I.forearm_depth(body, "right", R, np.array([0.3, 0.40, 0.70 - length - radius - 0.01]), sdf)
    assert far < 0.0  # too low for the forearm to reach the top


def test_a_table_is_held_where_the_forearms_clear_its_top(body):
    """The first height tried on a table (its apron, 15 cm below the top) puts the forearm
    through the top's edge; the grasp taken holds the top's edge instead."""
    mesh = _mesh("large_table")
    top = float(mesh.bounds[1, 2])
    g = plan_grasp(body, mesh, CATEGORIES["large_table"].default_size, "large_table", np.array([1.0, 0.0]),
                   support_z_m=top)
    up = np.linspace(0.05, 0.27, 12)
    for h in g.hands:
        above = h.wrist_t[None] + up[:, None] * np.array([0.0, 0.0, 1.0])
        assert (_inside(mesh, above) < 0.0).all()  # nothing of the table above the wrist
    # The naive first choice, had it been taken: a wrist under the top.
    from hoigen.procedural.interaction import BELOW_TOP_OF_HEIGHT

    assert top - BELOW_TOP_OF_HEIGHT * top < top - 0.1 and g.hands[0].wrist_t[2] > top - 0.1


def test_a_chair_reached_from_behind_its_backrest_is_not_held_by_its_seat(body):
    mesh = _mesh("wood_chair")
    sdf = MeshSDF(mesh)
    seat = CATEGORIES["wood_chair"].support_top.height_m
    back = float(mesh.bounds[0, 1])  # the backrest is at -y
    toward = np.array([0.0, -1.0])  # the person comes from behind the backrest
    g = plan_grasp(body, mesh, CATEGORIES["wood_chair"].default_size, "wood_chair", toward, support_z_m=seat)
    mid = np.mean([h.wrist_t for h in g.hands], axis=0)
    facing3 = np.array([0.0, 1.0, 0.0])
    assert not I.upper_body_blocked(body, mid, facing3, sdf)
    # Between the hands and the head of a person stooping over them there is nothing of the chair.
    H = body.height_m
    for end in (mid + np.array([0.0, 0.0, 0.27 * H]), mid + np.array([0.0, -0.2 * H, 0.27 * H])):
        line = mid[None] + np.linspace(0.0, 1.0, 80)[:, None] * (end - mid)[None]
        d = _inside(mesh, line)
        first_out = int(np.argmax(d < 0.0))
        assert (d[first_out:] < 0.003).all()
    # The seat's sides just in front of the backrest, the naive grasp, are flagged.
    assert I.upper_body_blocked(body, np.array([0.0, back + 0.08, seat + 0.04]), facing3, sdf)
    # A bin's hands on its outer faces are not: the line from inside it leaves through the top.
    bin_mesh = _mesh("trash_can")
    gb = plan_grasp(body, bin_mesh, CATEGORIES["trash_can"].default_size, "trash_can", toward)
    assert gb.style == "two_hand" and len(gb.hands) == 2


def test_arms_reaching_for_a_wide_box_keep_the_elbows_out_of_it(monkeypatch):
    """The body and box of corpus sequence 1 of seed 0, half squatting to it: IK started from the
    hanging arms folds the elbows in between the body and the box (9 cm deep)."""
    body = default_body(height_m=1.745, leg_ratio=0.530, arm_ratio=0.3187, hand_scale=0.929)
    size = np.array([0.5997, 0.5065, 0.4981])
    mesh = _mesh("large_box", size)
    g = plan_grasp(body, mesh, size, "large_box", np.array([-1.0, 0.0]), height_frac=0.45, finger_pitch_deg=38.0)
    obj_t = np.array([0.0, 0.0, 0.0])
    st = stand_for_grasp(g, body, obj_t, 0.0, posture="half_squat")
    start = standing_state(body, st.xy, st.yaw)

    def arm_depth(clip) -> float:
        joints, G = clip_fk(body, clip)
        s, e = body.capsules.world(joints, G)
        arms = np.isin(body.capsules.joint.numpy(), [JOINT_INDEX[f"{sd}_{j}"] for sd in ("left", "right")
                                                    for j in ("shoulder", "elbow")])
        w = np.linspace(0.0, 1.0, 7)[:, None]
        r = np.repeat(body.capsules.radius.numpy()[arms].astype(float), len(w))
        worst = -np.inf
        for t in range(0, clip.num_frames - 1, 2):  # the last frame is the grasp
            pts = (s[t, arms][:, None] + (e[t, arms] - s[t, arms])[:, None] * w[None]).reshape(-1, 3)
            worst = max(worst, float((_inside(mesh, pts) + r).max()))
        return worst

    def reach():
        m = Manipulation(body, "box", mesh, g, obj_t.copy(), rot_z(0.0), posture=st.posture, sdf=MeshSDF(mesh))
        return m.reach(start)

    good = reach()
    assert arm_depth(good) < 0.01
    monkeypatch.setattr(Manipulation, "_arms_out_of", lambda self, around, tr, ro, pb, hp, tl, sols: sols)
    monkeypatch.setattr(I, "PRE_GRASP_OFFSETS_M", I.PRE_GRASP_OFFSETS_M[:1])
    naive = reach()
    assert arm_depth(naive) > 0.02  # the bound of `hoigen eval motion`


def _corpus_depth(index: int) -> float:
    """Deepest body part into the furniture or the object over corpus sequence `index` (seed 0),
    by the naturalness metric's own body spheres (not the generator's clearance check)."""
    from hoigen.data.stats import sequence_naturalness
    from hoigen.data.synth import make_sequence

    (_, motion), *_ = make_sequence(index, 0)[0]
    return sequence_naturalness(motion).body_furniture_depth_max_m


@pytest.mark.parametrize("index", [
    22,  # a plastic box put down in the middle of a large table: arms relaxed in joint space while
         # standing up from across it swing a hand into the table (2.9 cm); they are led back to
         # the body first instead (1.9 cm). (Seq 57, a large table put down by its long edges, was
         # this case until large tables were tipped and pushed: its plain release now stays out.)
    12,  # a small box put on a table: the hands hanging at rest beside the thighs would be in the
         # table's edge (3.0 cm); they are held beside the body until the step back
])
def test_released_hands_keep_out_of_the_furniture(monkeypatch, index):
    """Corpus sequences (seed 0) whose plain release (fingers open as the hands leave along the
    normals, arms relaxing in joint space while standing up) puts a hand into the furniture; the
    release's own choice keeps them out (free hands are not drawn out of the way afterwards here:
    that is the next test)."""
    from hoigen.procedural import sequence

    monkeypatch.setattr(sequence, "keep_free_arms_out", lambda body, clip, *args, **kwargs: clip)
    assert _corpus_depth(index) <= 0.02  # the bound of `hoigen eval motion`
    monkeypatch.setattr(Manipulation, "release", lambda self, start: self._release(start, "leave", {}))
    assert _corpus_depth(index) > 0.02


def test_free_hands_left_in_the_furniture_are_drawn_out_of_it(monkeypatch):
    """Corpus sequence 12 with the plain release (its hanging hands 3.0 cm into the table's edge,
    above): drawing the free hands out of the way afterwards keeps them within the bound."""
    monkeypatch.setattr(Manipulation, "release", lambda self, start: self._release(start, "leave", {}))
    assert _corpus_depth(12) <= 0.02


def test_a_box_behind_a_chair_pulled_up_is_picked_up_from_beside_the_chair(monkeypatch, body):
    """The example dining room's plate box lies in the middle of the table's long side, and the
    chair pulled up there leaves 20 cm between its seat and the table's edge. Every stand straight
    behind the box (or turned up to 30 degrees) is in that gap, where the upright body's thighs
    are in the chair (or the walk there goes through it); the person stands beside the chair."""
    from hoigen.metrics.naturalness import body_spheres
    from hoigen.procedural.clearance import Furniture, Obstacle
    from hoigen.scene.objects import object_geometry
    from hoigen.scene.schema import load_scene

    scene = load_scene("examples/dining_room.json")
    objs = {o.name: o for o in scene.objects}
    box = objs["plate_box"]
    geo = {n: object_geometry(scene, o) for n, o in objs.items()}
    furniture = Furniture(tuple(Obstacle.of(geo[n], objs[n].position, objs[n].yaw_rad)
                                for n in ("table", "chair_south_1", "chair_south_2", "chair_north", "plate_box")))
    size = np.ptp(np.asarray(geo["plate_box"].mesh.bounds), axis=0)
    g = plan_grasp(body, geo["plate_box"].mesh, size, "small_box",
                   (rot_z(-box.yaw_rad) @ np.array([0.0, 1.0, 0.0]))[:2], object_z_m=box.position[2])
    chair = Furniture((Obstacle.of(geo["chair_north"], objs["chair_north"].position, objs["chair_north"].yaw_rad),))
    sph = body_spheres(body)

    def upright_in_chair(st) -> float:  # the metric's own body spheres, standing there upright
        joints, G = clip_fk(body, standing_state(body, st.xy, st.yaw))
        c = joints[:, sph.joint] + (G[:, sph.joint] @ sph.centres[..., None])[..., 0]
        return float(chair.depth(c[0], sph.radius).max())

    st = stand_for_grasp(g, body, np.asarray(box.position, float), box.yaw_rad, None, furniture, "half_squat")
    assert st.depth_m <= I.CLEARANCE_MARGIN_M
    assert upright_in_chair(st) <= 0.01
    # Checked bent only (the stand's upright body and the way in not looked at): in the chair.
    plain = I.stand_depths
    monkeypatch.setattr(I, "stand_depths", lambda *a, **k: plain(*a, **{**k, "arriving": False}))
    naive = stand_for_grasp(g, body, np.asarray(box.position, float), box.yaw_rad, None, furniture, "half_squat")
    assert upright_in_chair(naive) > 0.02


@pytest.mark.parametrize("index, control", [
    (114, "posture"),  # a chair on the floor reached from in front of its seat: the half squat's
                       # knees and neck run into the chair on the way down (6.2 cm); a stoop clears it
    (151, "nearer"),   # a chair whose pre-grasp points, 14-26 cm out, are only reached with an upper
                       # arm in its backrest (2.2 cm); the hands come in from 8 cm out
])
def test_reaching_bends_keep_out_of_the_object(monkeypatch, index, control):
    """Corpus sequences (seed 0) in empty rooms where the object itself is in the way of the bend,
    the chairs held as before backrests were held from behind and the arms were looked at in
    choosing the side of an object in an empty room (the side the person comes from is taken)."""
    from hoigen.procedural import sequence as S

    monkeypatch.setattr(S, "raised_side", lambda *a: None)
    monkeypatch.setattr(I, "raised_side", lambda *a: None)
    monkeypatch.setattr(S, "arms_depth", lambda *a: -np.inf)
    assert _corpus_depth(index) <= 0.02  # the bound of `hoigen eval motion`
    if control == "posture":
        plain = Manipulation._search_bend
        monkeypatch.setattr(Manipulation, "_search_bend", lambda self, *a, **k: plain(self, *a, **{**k, "switch": False}))
    else:  # (the elbow swung out at the end of the reach mends it too: without it as well)
        monkeypatch.setattr(I, "PRE_GRASP_OFFSETS_M", I.PRE_GRASP_OFFSETS_M[:3])
        monkeypatch.setattr(I, "REACH_SWIVEL_RAD", ())
    assert _corpus_depth(index) > 0.02


def test_a_hand_reaching_far_onto_a_table_rises_over_its_top(monkeypatch, body):
    """A small box in the middle of a dining table, reached from the table's long side (the
    dining example's plate box): the arms swung in step with the bend carry the hanging hand down
    into the top's edge as the trunk leans in; the arms leading the bend keep the hands out."""
    table = _mesh("large_table")
    top = float(table.bounds[1, 2])
    size = CATEGORIES["small_box"].default_size
    box = _mesh("small_box", size)
    yaw = np.radians(15.0)
    obj_t = np.array([0.0, 0.0, top])
    toward = rot_z(-yaw)[:2, :2] @ np.array([0.0, 1.0])  # the person comes from +y (object frame)
    from hoigen.procedural.clearance import Furniture

    furniture = Furniture().plus("table", table, MeshSDF(table), np.zeros(3), 0.0)
    g = plan_grasp(body, box, size, "small_box", toward, object_z_m=top, support_z_m=top)
    st = stand_for_grasp(g, body, obj_t, yaw, furniture=furniture)
    from hoigen.conventions import facing_vector

    # (7 cm behind the stand, where the hanging hands are clear of the top's edge)
    start = standing_state(body, st.xy - facing_vector(st.yaw) * 0.07, st.yaw)

    def hand_depth(clip) -> float:
        joints, G = clip_fk(body, clip)
        s, e = body.capsules.world(joints, G)
        names = body.capsules.names
        hands = np.array([any(k in n for k in ("forearm", "palm", "thumb", "index", "middle", "ring", "pinky"))
                          for n in names])
        w = np.linspace(0.0, 1.0, 5)[:, None]
        r = np.repeat(body.capsules.radius.numpy()[hands].astype(float), len(w))
        worst = -np.inf
        for t in range(0, clip.num_frames - 10, 2):  # the swing, not the hands on the box
            pts = (s[t, hands][:, None] + (e[t, hands] - s[t, hands])[:, None] * w[None]).reshape(-1, 3)
            worst = max(worst, float((_inside(table, pts) + r).max()))
        return worst

    def reach():
        m = Manipulation(body, "box", box, g, obj_t.copy(), rot_z(yaw), posture=st.posture, sdf=MeshSDF(box),
                         furniture=furniture)
        return m.reach(start)

    assert hand_depth(reach()) <= 0.01
    monkeypatch.setattr(I, "REACH_ARM_LEADS", (1.0,))  # the control: the swing in step only
    assert hand_depth(reach()) > 0.02  # the bound of `hoigen eval motion`


def test_a_free_hand_drawn_out_too_quickly_is_drawn_out_more_slowly(monkeypatch):
    """Corpus sequence 22 released as it was before its arms were led down while standing up
    (they relax in joint space, and an arm turning 0.4 rad in a frame counts as an IK flip; the
    release today leaves the hand less deep): after putting a plastic box on a table the person
    stands up beside its edge and the right palm, hanging, goes 2.9 cm into it. Drawing it out
    10 cm within the usual half second would turn the arm 0.42 rad in a frame (over the 0.3
    allowed), so that mend is refused; eased over twice as long it is made and the hand stays
    out."""
    from hoigen.procedural import free_arms

    assert _corpus_depth(22) <= 0.02
    monkeypatch.setattr(I, "ARM_FLIP_RAD", 0.4)
    monkeypatch.setattr(Manipulation, "_arms_fly_up", lambda self, *a: False)
    assert _corpus_depth(22) <= 0.02
    monkeypatch.setattr(free_arms, "FREE_ARM_EASES_FRAMES", (free_arms.FREE_ARM_EASE_FRAMES,))
    assert _corpus_depth(22) > 0.02


def test_a_chairs_backrest_is_found_and_held_at_its_sides_near_its_top(body):
    """The wood chair's backrest rises 0.44 m above its seat at -y (the catalog builds it there);
    come to from behind it, the hands hold the backrest's sides in its upper half, not the seat."""
    mesh = _mesh("wood_chair")
    size = CATEGORIES["wood_chair"].default_size
    seat = CATEGORIES["wood_chair"].support_top.height_m
    back = I.raised_side(mesh, size, seat)
    assert back is not None and back.axis == 1 and back.sign == -1.0
    assert np.allclose(back.direction, [0.0, -1.0])
    assert mesh.bounds[0, 1] - 1e-9 <= back.middle <= mesh.bounds[0, 1] + 0.06
    # Nothing rises over a table's top nor a box's: no raised side.
    for cat in ("large_table", "small_box"):
        top = CATEGORIES[cat].support_top.height_m if CATEGORIES[cat].support_top else None
        assert I.raised_side(_mesh(cat), CATEGORIES[cat].default_size, top) is None
    g = plan_grasp(body, mesh, size, "wood_chair", np.array([0.0, -1.0]), support_z_m=seat)
    h = float(size[2])
    for hand in g.hands:
        assert hand.wrist_t[2] > seat + 0.5 * (h - seat), hand.wrist_t  # upper half of the backrest
        assert abs(hand.wrist_t[1] - back.middle) < 0.08, hand.wrist_t  # beside it, not the seat's sides
    assert abs(g.facing_rad) < 1e-9  # facing +y (scene yaw 0): standing behind the backrest


def test_a_chair_come_to_from_its_front_is_taken_from_behind_its_backrest(body, tmp_path):
    """An empty room, the person in front of an armchair: the side they come from would have the
    seat held from the front (the corpus cases that went into the chair that way are below); the
    person walks round and holds the backrest's sides from behind, the body, hands and fingers
    aside, out of the chair until the grasp (trimesh's signed distance, not the generator's SDF)."""
    from hoigen.procedural.sequence import ObjectInfo, interaction_sequence
    from hoigen.scene import object_geometry
    from hoigen.scene.schema import parse_scene

    scene = parse_scene({"name": "chair", "room": {"size": [5.0, 5.0]}, "human": {"position": [2.5, 3.8], "yaw": 180},
                         "objects": [{"name": "chair", "category": "white_chair", "position": [2.5, 2.5, 0.0], "yaw": 0}]},
                        tmp_path)
    geo = object_geometry(scene, "chair")
    obj = ObjectInfo.from_geometry(geo)
    start_t = np.array([2.5, 2.5, 0.0])
    res = interaction_sequence(body, standing_state(body, np.array([2.5, 3.8]), np.pi), obj, start_t, 0.0,
                               np.array([1.2, 1.5, 0.0]), 0.0, rng=np.random.default_rng(0), room=scene.room.outline())
    back = I.raised_side(obj.mesh, obj.size, obj.support_z_m)
    assert back.axis == 1 and back.sign == -1.0  # the backrest at -y; the person starts at +y (in front)
    grasp_frame = res.contact["right"][0]
    stand = res.clip.trans[grasp_frame, :2]
    assert stand[1] < start_t[1] + back.middle, stand  # behind the backrest
    seat = float(obj.support_z_m)
    for side in ("left", "right"):
        wrist = res.grasp.hand(side).wrist_t
        assert wrist[2] > seat + 0.5 * (obj.size[2] - seat)
    hands = [JOINT_INDEX[n] for n in JOINT_INDEX if n.endswith("wrist") or n[:-1].endswith(("index", "middle", "ring", "pinky", "thumb"))]
    a, _ = res.interaction
    joints, G = clip_fk(body, res.clip)
    start, end = body.capsules.world(joints, G)
    keep = ~np.isin(body.capsules.joint.numpy(), hands)
    radius = body.capsules.radius.numpy().astype(float)[keep]
    world = geo.posed_mesh(start_t, 0.0)
    w = np.linspace(0.0, 1.0, 7)[:, None]
    worst = -np.inf
    for t in range(max(a - 60, 0), grasp_frame, 2):
        pts = (start[t, keep][:, None] + (end[t, keep] - start[t, keep])[:, None] * w[None]).reshape(-1, 3)
        d = _inside(world, pts) + np.repeat(radius, len(w))
        worst = max(worst, float(d.max()))
    assert worst <= 0.02, worst


@pytest.mark.parametrize("index", [
    14,   # a chair come to from behind its backrest, its seat held: the head over the backrest (6.0 cm)
    42,   # a chair come to from its side, its seat's front and back held: an upper arm in the backrest (3.1 cm)
    117,  # an armchair held by its seat from the front: a thigh in it on the way down (7.5 cm)
])
def test_chairs_held_by_their_backrest_keep_the_body_out_of_them(monkeypatch, index):
    """Corpus sequences (seed 0) of chairs in empty rooms: the naturalness metric's depth is in
    bound, and past it (> 2 cm) with the side taken as before (the one the person comes from,
    the seat held, the arms not looked at in an empty room)."""
    assert _corpus_depth(index) <= 0.02
    from hoigen.procedural import sequence as S

    monkeypatch.setattr(S, "raised_side", lambda *a: None)
    monkeypatch.setattr(I, "raised_side", lambda *a: None)
    monkeypatch.setattr(S, "arms_depth", lambda *a: -np.inf)
    _without_coming_in_from_nearer_in_the_posture(monkeypatch)  # (that keeps 14 and 117 out too)
    assert _corpus_depth(index) > 0.02


def _without_coming_in_from_nearer_in_the_posture(monkeypatch):
    """The reach as before the posture retry: a posture whose pre-grasp points are out of reach
    gives way to the half squat at once (not tried again from nearer first)."""
    plain = Manipulation._search_bend

    def search_bend(self, *args, **kwargs):
        out = plain(self, *args, **kwargs)
        self._pre_unreached = False
        return out

    monkeypatch.setattr(Manipulation, "_search_bend", search_bend)


def test_a_pedestal_side_table_is_held_by_its_tops_rim_not_its_column(monkeypatch):
    """Corpus seq 10 of seed 0: a round side table on a central column (fingers pitched 11 degrees
    down, the seq's grasp variation), held by the column 12 cm apart under the top (the forearms then rise through the top: 4.6 cm as it is let go); held by
    the top's rim instead. Checked with trimesh: nothing of the table straight above either hand."""
    body = default_body(height_m=1.6219, shoulder_width=0.3665, leg_ratio=0.5209, arm_ratio=0.2997, hand_scale=1.0181)
    size = np.array([0.5884, 0.5135, 0.4366])
    mesh = _mesh("small_table", size)
    top = float(mesh.bounds[1, 2])
    toward = np.array([0.63, -0.77])

    def under_top(g) -> bool:
        for h in g.hands:
            up = h.wrist_t[None] + np.linspace(0.03, 0.3, 10)[:, None] * np.array([0.0, 0.0, 1.0])
            if (_inside(mesh, up) > 0.0).any():
                return True
        return False

    g = plan_grasp(body, mesh, size, "small_table", toward, support_z_m=top, finger_pitch_deg=10.686)
    assert not under_top(g)
    assert min(abs(h.wrist_t[0]) for h in g.hands) > 0.2  # out at the rim, not at the column
    monkeypatch.setattr(I, "UNDER_TOP_PROBE_M", 5.0)  # the probe far out of the table: the check off
    naive = plan_grasp(body, mesh, size, "small_table", toward, support_z_m=top, finger_pitch_deg=10.686)
    assert under_top(naive) and max(abs(h.wrist_t[0]) for h in naive.hands) < 0.1


def test_a_stoop_that_misses_its_pre_grasp_point_comes_in_from_nearer(monkeypatch):
    """Corpus sequence 18 (seed 0): a small box in the middle of a desk, reached from the desk's
    end (the only side from which it can also be put down in the middle of the goal table). Bent
    in a stoop the hands cannot get 8 cm out beside the box before closing on it; the half squat
    taken instead (as before) lowers the chest 5 cm into the desk. The stoop coming in from 4 cm
    reaches it with the body out of the desk."""
    assert _corpus_depth(18) <= 0.02  # the bound of `hoigen eval motion`
    _without_coming_in_from_nearer_in_the_posture(monkeypatch)
    assert _corpus_depth(18) > 0.04


def test_arms_standing_up_from_across_a_table_come_down_rather_than_swing_up(monkeypatch):
    """Corpus sequence 160 (seed 0): a plastic box put down in the middle of a large table, the
    trunk bent over it, the arms reaching forward from it (raised above the trunk in its own
    frame). Relaxed in joint space as the trunk rises they swing up over the head and back down
    (both wrists 0.3 m above the head); led back toward the body instead, no wrist rises above
    the head, and the arm joints stay within the quality bound on angular speed."""
    from hoigen.data.synth import make_sequence
    from hoigen.io.rundir import body_for_motion
    from hoigen.metrics.motion import angular_speed_violations

    def over_head() -> tuple[float, object]:
        (_, m), *_ = make_sequence(160, 0)[0]
        body = body_for_motion(m)
        ph = [p["frames"] for s in m.segments for p in s.get("phases", []) if p["name"] in ("release", "stand_up")]
        f = np.arange(min(a for a, _ in ph), max(b for _, b in ph))
        joints = np.asarray(body.fk(m.trans[f].astype(float), m.root_orient[f].astype(float),
                                    m.pose_body[f].astype(float), None)[0])
        wrists = np.maximum(joints[:, JOINT_INDEX["left_wrist"], 2], joints[:, JOINT_INDEX["right_wrist"], 2])
        return float((wrists - joints[:, JOINT_INDEX["head"], 2]).max()), m

    up, m = over_head()
    assert up < 0.0
    rot = np.concatenate([m.root_orient, m.pose_body, m.pose_hand], axis=1).astype(float)
    assert angular_speed_violations(rot) == []
    monkeypatch.setattr(I, "RELAX_MAX_RISE_OF_STATURE", 10.0)  # never led back: relaxed in joint space
    assert over_head()[0] > 0.2
