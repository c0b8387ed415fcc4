"""Body-scene clearance of the procedural generator, on scenes built so that the naive way fails:
a box in the middle of a wide table (the naive reach puts the belly into the tabletop and the
naive walk goes through the table), and a walk whose straight line crosses an object that an
earlier step put there. Depths are checked
with trimesh's own signed distance on the capsules, not with the generator's clearance code."""

import numpy as np
import pytest
import trimesh

from hoigen.body.skeleton import default_body
from hoigen.procedural.clearance import Furniture, Obstacle
from hoigen.procedural.interaction import POSTURES, choose_posture
from hoigen.procedural.posture import clip_fk, standing_state
from hoigen.procedural.sequence import ObjectInfo, interaction_sequence
from hoigen.scene import object_geometry
from hoigen.scene.schema import parse_scene


@pytest.fixture(scope="module")
def body():
    return default_body()


TABLE_SCENE = {
    "name": "wide table",
    "room": {"size": [5.0, 5.0]},
    "human": {"position": [2.5, 0.6], "yaw": 0},
    "objects": [
        {"name": "table", "category": "large_table", "position": [2.5, 2.5, 0.0], "yaw": 0},
        {"name": "box", "category": "small_box", "position": [2.5, 2.5, 0.75], "yaw": 0},
    ],
}


def _capsule_depth(body, clip, mesh_world: trimesh.Trimesh, skip_joints=()) -> float:
    """Deepest point of the capsules' axes + radius inside the mesh, by trimesh (metres)."""
    joints, G = clip_fk(body, clip)
    start, end = body.capsules.world(joints, G)
    radius = body.capsules.radius.numpy().astype(float)
    keep = ~np.isin(body.capsules.joint.numpy(), list(skip_joints))
    w = np.linspace(0.0, 1.0, 7)[:, None]
    worst = -np.inf
    for t in range(0, clip.num_frames, 3):
        pts = (start[t, keep][:, None] + (end[t, keep] - start[t, keep])[:, None] * w[None]).reshape(-1, 3)
        r = np.repeat(radius[keep], len(w))
        lo, hi = mesh_world.bounds
        near = np.all((pts > lo - 0.12) & (pts < hi + 0.12), axis=1)
        if near.any():
            d = trimesh.proximity.signed_distance(mesh_world, pts[near]) + r[near]  # > 0: inside
            worst = max(worst, float(d.max()))
    return worst


def test_furniture_depth_of_spheres_against_a_box_has_the_known_answer():
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    box.apply_translation((0.0, 0.0, 0.5))  # bottom-centre origin, like scene objects
    geom = type("G", (), {"name": "cube", "mesh": box, "sdf": None})()
    from hoigen.scene.mesh import MeshSDF

    geom.sdf = MeshSDF(box)
    f = Furniture((Obstacle.of(geom, np.array([2.0, 0.0, 0.0]), 0.0),))
    pts = np.array([[2.0, 0.0, 1.05], [2.0, 0.0, 0.9], [2.0, 0.0, 3.0], [-5.0, 0.0, 0.5]])
    d = f.depth(pts, 0.1)
    assert d[0] == pytest.approx(0.05, abs=1e-6)  # 5 cm above the top, radius 10 cm
    assert d[1] == pytest.approx(0.2, abs=1e-6)  # 10 cm inside
    assert d[2] == -np.inf  # 2 m above: pruned by the box, nothing to touch
    assert d[3] == -np.inf  # pruned: far from every obstacle
    assert not Furniture() and (Furniture().depth(pts) == -np.inf).all()


def test_posture_follows_the_height_and_varies_across_seeds(body):
    H = body.height_m
    assert choose_posture(body, 0.95 * 0.47 * H) in ("stoop", "half_squat")
    floor = {choose_posture(body, 0.05, 2.0, np.random.default_rng(s)) for s in range(40)}
    assert floor == {"squat", "half_squat"}  # nobody reaches the floor with straight legs
    low = {choose_posture(body, 0.2 * H, 2.0, np.random.default_rng(s)) for s in range(60)}
    assert low == set(POSTURES)
    heavy = {choose_posture(body, 0.05, 25.0, np.random.default_rng(s)) for s in range(40)}
    assert heavy <= {"squat", "half_squat"}  # nobody stoops for a heavy thing on the floor


def test_box_in_the_middle_of_a_wide_table_is_reached_without_entering_it(body, tmp_path):
    scene = parse_scene(TABLE_SCENE, tmp_path)
    table = object_geometry(scene, "table")
    box = object_geometry(scene, "box")
    t_table = np.array([2.5, 2.5, 0.0])
    furniture = Furniture((Obstacle.of(table, t_table, 0.0),))
    start = standing_state(body, np.array([2.5, 0.6]), 0.0)
    goal = np.array([1.0, 1.0, 0.0])
    res = interaction_sequence(body, start, ObjectInfo.from_geometry(box), np.array([2.5, 2.5, 0.75]), 0.0,
                               goal, 0.0, rng=np.random.default_rng(0), furniture=furniture,
                               start_keep_out=table.footprint(t_table, 0.0), goal_keep_out=None,
                               room=scene.room.outline())
    # Hands reach the box (the grasp holds it) while the trunk, legs and head stay out of the table.
    hands = tuple(j for j in range(16, 55) if j not in (16, 17))  # shoulders down the arms: may touch
    depth = _capsule_depth(body, res.clip, table.posed_mesh(t_table, 0.0), skip_joints=hands)
    assert depth <= 0.02, depth
    # The object really moved to its goal.
    t_end = res.clip.objects["box"][0][-1]
    assert np.linalg.norm(t_end[:2] - goal[:2]) < 0.01


def test_walk_is_replanned_around_an_object_an_earlier_step_moved(tmp_path):
    from shapely.geometry import LineString

    from hoigen.planner.paths import HUMAN_RADIUS_M, walk_path
    from hoigen.planner.solver import Pose

    scene = parse_scene({"name": "hall", "room": {"size": [6.0, 3.0]}, "human": {"position": [0.5, 1.5], "yaw": -90},
                         "objects": [{"name": "bin", "category": "trash_can", "position": [5.5, 0.4, 0.0]}]},
                        tmp_path)
    # An earlier step put the bin right on the straight line from (0.5, 1.5) to (5.5, 1.5).
    poses = {"bin": Pose((3.0, 1.5, 0.0), 0.0)}
    path = walk_path(scene, poses, (0.5, 1.5), (5.5, 1.5))
    assert path is not None and np.allclose(path[0], (0.5, 1.5)) and np.allclose(path[-1], (5.5, 1.5))
    fp = object_geometry(scene, "bin").footprint((3.0, 1.5, 0.0), 0.0)
    assert LineString(path).distance(fp) >= HUMAN_RADIUS_M - 0.05
    # At the bin's old place the straight line would have been fine.
    straight = walk_path(scene, {"bin": Pose((5.5, 0.4, 0.0), 0.0)}, (0.5, 1.5), (5.5, 1.5))
    assert len(straight) >= 2 and LineString(straight).length < 5.2


def test_a_turn_within_the_walk_that_would_swing_into_a_box_keeps_closer_to_its_path(body):
    """Standing facing +y with a box ahead on the left, a walk to a point 2 m to the left (-x):
    the walk's usual arc (radius 0.45 m) swings the body into the box; with the box given as
    furniture it turns tighter and stays out (depth measured by trimesh)."""
    from hoigen.procedural.sequence import Approach, navigate

    box = trimesh.creation.box((0.4, 0.4, 0.5))
    box.apply_translation((0.0, 0.0, 0.25))
    where = np.array([-0.35, 0.7, 0.0])
    from hoigen.scene.mesh import MeshSDF

    furniture = Furniture((Obstacle.posed("box", box, MeshSDF(box), where, 0.0),))
    world = box.copy()
    world.apply_translation(where)
    start = standing_state(body, np.zeros(2), 0.0)
    approach = Approach(grasp=None, stand_xy=np.array([-2.0, 0.0]), stand_yaw=np.pi / 2)
    path = np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.0]])
    naive = navigate(body, start, approach, path, rng=np.random.default_rng(0))
    kept = navigate(body, start, approach, path, rng=np.random.default_rng(0), furniture=furniture)
    assert _capsule_depth(body, naive, world) > 0.03  # the naive way fails
    assert _capsule_depth(body, kept, world) <= 0.02
    assert np.allclose(kept.trans[-1, :2], [-2.0, 0.0], atol=0.03)


def test_a_put_down_no_side_can_reach_does_not_make_the_pick_up_worse(body, tmp_path):
    """A box near the end of a desk against the wall, to go to the middle of a bed that no side
    reaches without the legs in the bed (the put-down stand is as deep for every side): the
    pick-up is still made from a side where the body stands clear of the desk (outside its
    footprint), not from the first side tried of those tied."""
    from shapely.geometry import Point

    from hoigen.procedural.sequence import choose_approach

    scene = parse_scene({
        "name": "bedroom", "room": {"size": [5.0, 4.5]}, "human": {"position": [3.0, 0.9], "yaw": 0},
        "objects": [{"name": "bed", "category": "bed", "position": [1.0, 3.4, 0.0], "yaw": 180},
                    {"name": "desk", "category": "desk", "position": [3.7, 4.15, 0.0], "yaw": 180},
                    {"name": "box", "category": "small_box", "position": [3.4, 4.15, 0.75], "yaw": 180}]}, tmp_path)
    geo = {n: object_geometry(scene, n) for n in ("bed", "desk", "box")}
    furniture = Furniture(tuple(Obstacle.of(geo[n], np.asarray(scene.object(n).position, float),
                                            scene.object(n).yaw_rad) for n in ("bed", "desk")))
    pi = np.pi
    approach = choose_approach(body, ObjectInfo.from_geometry(geo["box"]), np.array([3.4, 4.15, 0.75]), pi,
                               np.array([1.0, 3.385, 0.58]), pi, np.array([3.0, 0.9]),
                               room=scene.room.outline(), furniture=furniture, rng=np.random.default_rng(0))
    desk = geo["desk"].footprint(np.array([3.7, 4.15, 0.0]), pi)
    assert not desk.contains(Point(*approach.stand_xy)), approach.stand_xy


def test_a_chair_pulled_up_where_the_straight_stand_is_is_stood_beside(body, tmp_path):
    """A chair pushed in at the table just right of where the person would stand straight behind
    the grasp of a box in the table's middle: every stand straight back reaches into the chair
    (the naive way fails), so the person faces the box from up to 30 degrees to the side, with
    the body clear of the chair (trimesh's signed distance, not the stand search's own depth)."""
    from hoigen.grasp.provider import GraspRequest, make_grasp_provider
    from hoigen.procedural.clearance import CLEARANCE_MARGIN_M
    from hoigen.procedural.interaction import DEFAULT_POSTURE, _stand_around, stand_for_grasp

    scene = parse_scene({"name": "pulled-up chair", "room": {"size": [5.0, 5.0]},
                         "human": {"position": [2.5, 0.6], "yaw": 0},
                         "objects": [{"name": "table", "category": "large_table", "position": [2.5, 2.5, 0.0], "yaw": 0},
                                     {"name": "chair", "category": "wood_chair", "position": [2.75, 1.8, 0.0], "yaw": 0},
                                     {"name": "box", "category": "small_box", "position": [2.5, 2.5, 0.75], "yaw": 0}]},
                        tmp_path)
    geo = {n: object_geometry(scene, n) for n in ("table", "chair", "box")}
    obj = ObjectInfo.from_geometry(geo["box"])
    box_t = np.array([2.5, 2.5, 0.75])
    furniture = Furniture(tuple(Obstacle.of(geo[n], np.asarray(scene.object(n).position, float), 0.0)
                                for n in ("table", "chair"))).plus("box", obj.mesh, obj.sdf, box_t, 0.0)
    grasp = make_grasp_provider("rule").grasp(body, GraspRequest(obj.mesh, obj.size, obj.category, np.array([0.0, -1.0]),
                                                                 object_z_m=0.75, support_z_m=obj.support_z_m, sdf=obj.sdf))
    straight, _ = _stand_around(grasp, body, box_t, 0.0, None, furniture, DEFAULT_POSTURE, 0.0)
    assert straight.depth_m > 0.02, straight.depth_m
    stand = stand_for_grasp(grasp, body, box_t, 0.0, None, furniture, DEFAULT_POSTURE)
    assert stand.depth_m <= CLEARANCE_MARGIN_M
    swing = np.degrees(stand.yaw - grasp.facing_rad)
    assert min(abs(abs(swing) - 15.0), abs(abs(swing) - 30.0)) < 1e-6, swing
    assert stand.xy[0] < 2.5  # away from the chair, which is to the right
    fixed = stand_for_grasp(grasp, body, box_t, 0.0, None, furniture, DEFAULT_POSTURE, swing=False)
    assert np.allclose(fixed.xy, straight.xy) and fixed.yaw == straight.yaw  # what the diffusion generator asks
    still = standing_state(body, stand.xy, stand.yaw)
    assert _capsule_depth(body, still, geo["chair"].posed_mesh(np.array([2.75, 1.8, 0.0]), 0.0)) <= 0.02


def _high_shelf(body, tmp_path):
    """A box carried from the floor onto the top of a 1.2 m bookcase: (result, shelf mesh posed, goal,
    the box's vertices)."""
    scene = parse_scene({"name": "high shelf", "room": {"size": [5.0, 5.0]}, "human": {"position": [2.5, 0.6], "yaw": 0},
                         "objects": [{"name": "shelf", "category": "shelf", "position": [2.5, 4.6, 0.0], "yaw": 180},
                                     {"name": "box", "category": "small_box", "position": [2.5, 2.0, 0.0], "yaw": 0}]},
                        tmp_path)
    geo = {n: object_geometry(scene, n) for n in ("shelf", "box")}
    shelf_t = np.array([2.5, 4.6, 0.0])
    furniture = Furniture((Obstacle.of(geo["shelf"], shelf_t, np.pi),))
    goal = np.array([2.5, 4.6, 1.2])
    res = interaction_sequence(body, standing_state(body, np.array([2.5, 1.2]), 0.0), ObjectInfo.from_geometry(geo["box"]),
                               np.array([2.5, 2.0, 0.0]), 0.0, goal, 0.0, rng=np.random.default_rng(0),
                               furniture=furniture, room=scene.room.outline())
    return res, geo["shelf"].posed_mesh(shelf_t, np.pi), goal, np.asarray(geo["box"].mesh.vertices, float)


def test_an_object_put_up_onto_a_high_shelf_goes_up_first_then_over(monkeypatch, body, tmp_path):
    """A box onto the top of a 1.2 m bookcase, carried up to it below the top (the raise on
    arrival left out): it rises to the top's height before it moves over it (moving over first
    would push it and the forearms into the bookcase's front), and lands exactly; the arms stay
    out of the bookcase (trimesh's signed distance)."""
    from hoigen.procedural import sequence as S

    monkeypatch.setattr(S, "_raised_on_arrival", lambda body, m, furniture, walk_clip, over_z: walk_clip)
    res, shelf, goal, _ = _high_shelf(body, tmp_path)
    phase = next(p for p in res.clip.phases if p["name"] == "put_down")
    t = res.clip.objects["box"][0][phase["start"]:phase["end"]]
    xy = np.linalg.norm(t[:, :2] - goal[:2], axis=1) / max(np.linalg.norm(t[0, :2] - goal[:2]), 1e-9)
    z = (t[:, 2] - t[0, 2]) / (goal[2] - t[0, 2])
    assert goal[2] > t[0, 2] + 0.2  # it is carried lower than the top
    half_way = int(np.argmax(xy <= 0.5))
    assert z[half_way] >= 0.9, (half_way, z[half_way])
    assert np.linalg.norm(t[-1] - goal) < 1e-6
    arms_and_body = tuple(range(20, 55))  # the wrists and fingers hold the box at the top
    depth = _capsule_depth(body, res.clip, shelf, skip_joints=arms_and_body)
    assert depth <= 0.02, depth


def test_an_object_carried_up_to_a_high_shelf_is_raised_over_its_top_on_the_last_steps(monkeypatch, body, tmp_path):
    """The same box and bookcase: the walk's last pose holds the box in the bookcase's front, below
    its top; over the last steps the hands raise it so that its bottom ends above the top, and it
    is set down over, then onto it. From the carry to the release the arms and fingers stay out of
    the bookcase (trimesh's signed distance on the capsules), which they enter without the raise
    (1.9 cm: the fingers under the box as it slides up the front), and the box goes in less."""
    from hoigen.clip import Clip
    from hoigen.procedural import sequence as S

    def depths(res, shelf, v) -> tuple[float, float]:
        a = next(p for p in res.clip.phases if p["name"] == "carry")["start"]
        b = next(p for p in res.clip.phases if p["name"] == "put_down")["end"]
        c = res.clip
        t, R = c.objects["box"][0][a:b], c.objects["box"][1][a:b]
        pts = (t[::2, None] + np.einsum("tij,vj->tvi", R[::2], v)).reshape(-1, 3)
        box = float(trimesh.proximity.signed_distance(shelf, pts).max())
        arms = _capsule_depth(body, Clip(c.trans[a:b], c.root_orient[a:b], c.pose_body[a:b], c.pose_hand[a:b],
                                         c.contacts[a:b]), shelf, skip_joints=tuple(range(20)))
        return box, arms

    res, shelf, goal, v = _high_shelf(body, tmp_path)
    put = next(p for p in res.clip.phases if p["name"] == "put_down")
    t = res.clip.objects["box"][0]
    assert t[put["start"], 2] >= goal[2] + 0.02  # over the top when the walk ends
    assert np.linalg.norm(t[put["end"] - 1] - goal) < 1e-6
    carry = next(p for p in res.clip.phases if p["name"] == "carry")
    assert t[carry["start"], 2] < goal[2] - 0.2  # carried low before that
    box, arms = depths(res, shelf, v)
    monkeypatch.setattr(S, "_raised_on_arrival", lambda body, m, furniture, walk_clip, over_z: walk_clip)
    (tmp_path / "plain").mkdir()
    box_plain, arms_plain = depths(_high_shelf(body, tmp_path / "plain")[0], shelf, v)
    assert arms <= 0.0 and arms_plain > 0.015, (arms, arms_plain)
    assert box <= 0.02 and box < box_plain, (box, box_plain)



def test_arms_that_would_end_a_high_put_down_across_the_box_swing_their_elbows_out(monkeypatch, tmp_path):
    """The dining room's plate box put from the table onto the 1.2 m sideboard: kept as the carry
    had them, the arms end the put-down with the right forearm across the box's near edge, 1.7 cm
    inside it as the hands let go (trimesh's signed distance on the capsules, 7 points each); the
    arms swing their elbows round the shoulder-wrist line over the put-down instead (the hands stay
    on the grasp: the box lands on its goal) and end it at most 1.2 cm inside (a forearm touching
    the edge)."""
    import json
    import shutil
    from pathlib import Path

    from hoigen.clip import Clip
    from hoigen.conventions import JOINT_INDEX
    from hoigen.io.motion import load_motion
    from hoigen.io.rundir import body_for_motion
    from hoigen.planner.pipeline import plan_scene
    from hoigen.procedural import interaction as I
    from hoigen.scene import load_scene
    from hoigen.synthesis import synthesize

    upper_arms = [JOINT_INDEX[f"{s}_{j}"] for s in ("left", "right") for j in ("shoulder", "elbow")]

    def arms_in_box(run) -> float:
        shutil.copy(Path(__file__).resolve().parents[2] / "examples" / "dining_room.json", run / "scene.json")
        plan = json.loads(plan_scene(run / "scene.json", "put the plate box on the sideboard", out_dir=run).read_text())
        goal = plan["steps"][0]["goal"]
        motion = load_motion(synthesize(run))
        seg = next(s for s in motion.segments if s["kind"] == "interaction")
        k = next(p for p in seg["phases"] if p["name"] == "put_down")["frames"][1]  # the release's first frame
        i = motion.object_names.index("plate_box")
        assert np.linalg.norm(motion.object_trans[i, k] - np.array(goal["position"])) < 1e-4
        box = object_geometry(load_scene(run / "scene.json"), "plate_box").posed_mesh(
            np.array(goal["position"]), np.radians(goal["yaw"]))
        last = Clip(*(np.asarray(a[k:k + 1], float) for a in (motion.trans, motion.root_orient, motion.pose_body,
                                                               motion.pose_hand, motion.contacts)))
        return _capsule_depth(body_for_motion(motion), last, box,
                              skip_joints=tuple(j for j in range(55) if j not in upper_arms))

    (tmp_path / "swung").mkdir()
    swung = arms_in_box(tmp_path / "swung")
    monkeypatch.setattr(I, "PUT_DOWN_SWIVEL_RAD", ())
    (tmp_path / "plain").mkdir()
    plain = arms_in_box(tmp_path / "plain")
    assert plain > 0.015 and swung <= 0.0125, (swung, plain)


def test_a_stand_no_walk_leads_to_is_not_chosen(monkeypatch, tmp_path):
    """The dining room's plate box lies in the middle of a table hemmed in by chairs; the stand
    facing the person (between the two south chairs, against the table) is where no walk leads
    (A* finds no free cell near it), and walking there anyway took the thigh 6.2 cm into the
    table. The side chosen is one a walk around the scene reaches; without that check it is not."""
    import json
    import shutil
    from pathlib import Path

    from hoigen.io.motion import load_motion
    from hoigen.planner.paths import walk_path
    from hoigen.planner.pipeline import plan_scene
    from hoigen.planner.solver import Pose
    from hoigen.procedural import generator as G
    from hoigen.scene import load_scene
    from hoigen.synthesis import synthesize

    def stand_of_first_pick_up(run):
        shutil.copy(Path(__file__).resolve().parents[2] / "examples" / "dining_room.json", run / "scene.json")
        plan_scene(run / "scene.json", "put the table next to the sideboard", out_dir=run)
        motion = load_motion(synthesize(run))
        seg = next(s for s in motion.segments if s["kind"] == "interaction")
        assert seg["object"] == "plate_box"
        k = next(p for p in seg["phases"] if p["name"] == "reach")["frames"][0]
        scene = load_scene(run / "scene.json")
        poses = {o.name: Pose(tuple(float(v) for v in o.position), o.yaw_rad) for o in scene.objects}
        return walk_path(scene, poses, scene.human.position[:2], motion.trans[k, :2], exclude=("plate_box",))

    (tmp_path / "checked").mkdir()
    assert stand_of_first_pick_up(tmp_path / "checked") is not None
    plain = G.choose_approach
    monkeypatch.setattr(G, "choose_approach", lambda *a, reachable=None, **k: plain(*a, **k))
    (tmp_path / "plain").mkdir()
    assert stand_of_first_pick_up(tmp_path / "plain") is None


def _cube(x: float, y: float) -> Furniture:
    """A 1 m cube standing on the floor, centred at (x, y)."""
    from hoigen.scene.mesh import MeshSDF

    box = trimesh.creation.box((1.0, 1.0, 1.0))
    box.apply_translation((0.0, 0.0, 0.5))
    geom = type("G", (), {"name": "cube", "mesh": box, "sdf": MeshSDF(box)})()
    return Furniture((Obstacle.of(geom, np.array([x, y, 0.0]), 0.0),))


def _wall(x_face: float) -> Furniture:
    """A 1 m cube whose -x face is at x = x_face."""
    return _cube(x_face + 0.5, 0.0)


def test_the_room_a_hand_needs_to_let_go_has_the_known_depth():
    """A palm 0.2 m out along +x of the object's centre, on a face whose normal is +x: its room
    (3 cm spheres out to 12 cm along the normal) reaches x = 0.35 m; a wall whose face is at
    x = 0.3 m is 5 cm into it, one at 0.5 m is clear, and turned a quarter the hand faces away."""
    from hoigen.grasp.types import Grasp, HandGrasp
    from hoigen.procedural.sequence import HAND_ROOM_M, HAND_ROOM_RADIUS_M, hands_room_depth

    hand = HandGrasp("right", np.eye(3), np.array([0.2, 0.0, 0.3]), np.zeros(45), np.array([1.0, 0.0, 0.0]),
                     0.0, 0.0)
    grasp = Grasp((hand,), 0.0, 0.0, 0.1, "one_hand")
    assert HAND_ROOM_M + HAND_ROOM_RADIUS_M == pytest.approx(0.15)
    assert hands_room_depth(grasp, _wall(0.3), np.zeros(3), 0.0) == pytest.approx(0.05, abs=1e-3)
    assert hands_room_depth(grasp, _wall(0.5), np.zeros(3), 0.0) < 0.0
    assert hands_room_depth(grasp, _wall(0.3), np.zeros(3), np.pi / 2) < 0.0


def test_the_step_away_from_a_put_down_does_not_back_into_what_is_behind(body):
    """Let go of something with a table 30 cm behind the pelvis: the full step back (0.3 m) would
    take the legs into it; the step taken keeps the body out (no deeper than 1.5 cm)."""
    from hoigen.procedural.sequence import STEP_AWAY_M, _step_away, walk_depths

    start = standing_state(body, np.zeros(2), 0.0)  # facing +y
    table = _cube(0.0, -0.8)  # its +y face 0.3 m behind
    assert STEP_AWAY_M == pytest.approx(0.3)
    plain = _step_away(body, start, 1.0, np.random.default_rng(0), None)
    assert walk_depths(body, table, plain).max() > 0.05
    away = _step_away(body, start, 1.0, np.random.default_rng(0), table)
    assert away is None or walk_depths(body, table, away).max() <= 0.015


def _run_naturalness(run, scene_file: str, instruction: str):
    """The naturalness figures (as `hoigen eval motion` computes them) of the offline plan of
    `instruction` on the example scene `scene_file`, synthesized into the folder `run`."""
    import shutil
    from pathlib import Path

    from hoigen.data.stats import sequence_naturalness
    from hoigen.io.rundir import load_run
    from hoigen.planner.pipeline import plan_scene
    from hoigen.synthesis import synthesize

    shutil.copy(Path(__file__).resolve().parents[2] / "examples" / scene_file, run / "scene.json")
    plan_scene(run / "scene.json", instruction, out_dir=run)
    synthesize(run)
    r = load_run(run)
    return sequence_naturalness(r.pick(False), r.body, r.scene)


def test_a_box_set_down_against_a_door_is_not_held_by_the_face_toward_it(monkeypatch, tmp_path):
    """The office's moving box put 10 cm in front of the door: held by the faces along the door,
    one hand went between the box and the door and the upper arm 6 cm into the door standing up
    from the put-down. The side whose hands have room there is chosen: the body stays within
    `hoigen eval motion`'s 2 cm of every piece of furniture."""
    from hoigen.procedural import sequence

    def body_depth(run):
        return _run_naturalness(run, "office.json", "put the moving box next to the door").body_furniture_depth_max_m

    (tmp_path / "roomy").mkdir()
    assert body_depth(tmp_path / "roomy") <= 0.02
    monkeypatch.setattr(sequence, "hands_room_depth", lambda *a: -np.inf)
    (tmp_path / "plain").mkdir()
    assert body_depth(tmp_path / "plain") > 0.04


def test_the_hands_do_not_reach_through_the_wall_for_a_box_beside_it(monkeypatch, tmp_path):
    """The living room's storage bin stands 20 cm from the south wall: its hand on that side
    came onto the face from outside the room (a finger 10.8 cm beyond the wall; 3.7 cm since
    the elbows swing out at the grasp). With the walls among the obstacles the body stays inside
    (`hoigen eval motion`'s wall depth)."""
    from hoigen.procedural import generator

    def wall_depth(run):
        return _run_naturalness(run, "living_room.json",
                                "put the storage bin next to the side table").body_wall_depth_max_m

    (tmp_path / "walled").mkdir()
    assert wall_depth(tmp_path / "walled") <= 0.02
    monkeypatch.setattr(generator, "wall_obstacles", lambda room: ())
    (tmp_path / "open").mkdir()
    assert wall_depth(tmp_path / "open") > 0.03


def test_an_elbow_fallen_in_over_a_wide_bins_rim_at_the_grasp_swings_out(monkeypatch, tmp_path):
    """The living room's storage bin (55 cm long) is taken by the lips at its two ends from its
    long side: the arm IK carried on from the pre-grasp pose kept the left elbow inside the bin's
    outline, the forearm 2.2 cm over its near rim as the hands closed (`hoigen eval motion`'s body
    depth). Swung out round the shoulder-wrist line on the hands' last way in, the arms stay
    within the 2 cm bound."""
    from hoigen.procedural import interaction

    def body_depth(run):
        return _run_naturalness(run, "living_room.json",
                                "put the storage bin next to the side table").body_furniture_depth_max_m

    (tmp_path / "swung").mkdir()
    assert body_depth(tmp_path / "swung") <= 0.012
    monkeypatch.setattr(interaction, "REACH_SWIVEL_RAD", ())
    (tmp_path / "plain").mkdir()
    assert body_depth(tmp_path / "plain") > 0.02


def test_an_elbow_in_the_furniture_beside_the_put_down_stand_is_tucked_in_on_arrival(monkeypatch, tmp_path):
    """The dining room's north chair put beside the sideboard is carried by its backrest's ends:
    arriving at the stand, the elbow on the sideboard's side stuck out 3.8 cm into it
    (`hoigen eval motion`'s body depth over the carry's last frames). Swung in round the
    shoulder-wrist line over the last steps (the hands and the chair where they were), the arms
    stay within the 2 cm bound there."""
    from hoigen.io.motion import load_motion
    from hoigen.procedural import interaction

    def arrival_depth(run):
        nat = _run_naturalness(run, "dining_room.json", "move the chair_north next to the sideboard")
        seg = next(s for s in load_motion(run / "motion.npz").segments if s["kind"] == "interaction")
        end = next(p for p in seg["phases"] if p["name"] == "put_down")["frames"][0]
        return float(nat.per_frame["body_furniture_depth_m"][end - 10:end + 1].max())

    (tmp_path / "tucked").mkdir()
    assert arrival_depth(tmp_path / "tucked") <= 0.02
    monkeypatch.setattr(interaction.Manipulation, "tucked_on_arrival", lambda self, clip: clip)
    (tmp_path / "plain").mkdir()
    assert arrival_depth(tmp_path / "plain") > 0.03

