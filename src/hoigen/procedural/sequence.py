"""One full human-object interaction as a procedural clip: walk to a standing point facing the
object, reach and grasp, lift, carry it along a path, put it down exactly at its goal pose,
release, step away. Used by the corpus generator and by plan-driven synthesis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from hoigen.body.skeleton import BodyModel
from hoigen.conventions import FPS, facing_vector
from hoigen.geometry.rotations import rot_z, yaw_from_matrix
from hoigen.procedural.clip import Clip, concat
from hoigen.procedural.interaction import BODY_RADIUS_OF_STATURE, Grasp, Manipulation, plan_grasp
from hoigen.procedural.locomotion import walk
from hoigen.procedural.posture import SIDES, heading_of, wrap_angle
from hoigen.scene.mesh import MeshSDF

# Carrying is slower than walking free.
CARRY_SPEED_OF_WALK = 0.8
# After the release the person steps back this far (metres, body of 1.70 m) before moving on.
STEP_AWAY_M = 0.3
# Approach waypoints this close to the standing point are dropped (they would make a hook).
APPROACH_JOIN_M = 0.4
# The walk toward the object stops short of nothing: a standing point this close is not walked to.
MIN_WALK_M = 0.03
MIN_TURN_RAD = np.radians(3.0)
LEAD_IN_M = 0.5  # the last stretch of the approach, walked straight at the object
BODY_CLEARANCE_OF_STATURE = 0.08  # a standing point this close to furniture or walls is in the way

# Object nouns for action texts in the FullBodyManipulation style ("lift the box, ...").
OBJECT_NOUNS: dict[str, str] = {
    "large_box": "box", "small_box": "box", "plastic_box": "box", "box": "box",
    "wood_chair": "chair", "white_chair": "chair", "large_table": "table", "small_table": "table",
    "desk": "desk", "monitor": "monitor", "floor_lamp": "lamp", "clothes_stand": "clothes stand",
    "tripod": "tripod", "trash_can": "trash can", "suitcase": "suitcase", "tv": "tv",
    "yoga_mat": "yoga mat",
}


def object_noun(category: str) -> str:
    return OBJECT_NOUNS.get(category, category.replace("_", " "))


def action_text(category: str) -> str:
    """The dataset-style action text of moving one object: "lift the box, move the box, put down the box"."""
    n = object_noun(category)
    return f"lift the {n}, move the {n}, put down the {n}"


@dataclass
class ObjectInfo:
    """What an interaction needs to know about an object: its mesh (object frame), bbox size
    (3,), catalog category, the height of its own top (object frame) if it has one, and the
    mesh's MeshSDF (None: each grasp plan builds one)."""

    name: str
    category: str
    size: np.ndarray
    mesh: trimesh.Trimesh
    support_z_m: float | None = None
    sdf: MeshSDF | None = None

    @classmethod
    def from_geometry(cls, geom) -> "ObjectInfo":
        """From a scene.objects.ObjectGeometry."""
        top = None if geom.support is None else float(geom.support.z_m)
        return cls(geom.name, geom.category, np.asarray(geom.size, float), geom.mesh, top, geom.sdf)


@dataclass
class GraspVariation:
    """Corpus variations of a grasp: one-hand side, grasp height (fraction of the height),
    finger pitch (degrees); None = the defaults."""

    side: str | None = None
    height_frac: float | None = None
    finger_pitch_deg: float | None = None
    style: str | None = None


@dataclass
class InteractionResult:
    """A clip holding one object's whole interaction and where its parts are (frame ranges
    [start, end), end exclusive, within the clip):

    navigation: the walk to the standing point; interaction: reach to step-away; contact:
    per hand side, the frames from the grasp to the release (inclusive) as [grasp, release + 1);
    grasp: the grasp used; goal: the object's final pose (position (3,), yaw)."""

    clip: Clip
    navigation: tuple[int, int]
    interaction: tuple[int, int]
    contact: dict[str, tuple[int, int]]
    grasp: Grasp
    phases: list[dict] = field(default_factory=list)


def _yaw_of(R: np.ndarray) -> float:
    return float(yaw_from_matrix(np.asarray(R, float)))


def toward_local(obj_t: np.ndarray, obj_yaw: float, from_xy: np.ndarray) -> np.ndarray:
    """Direction (2,) in the object frame from the object to a floor point."""
    d = np.asarray(from_xy, float)[:2] - np.asarray(obj_t, float)[:2]
    return rot_z(-float(obj_yaw))[:2, :2] @ d


def walk_to(body: BodyModel, start: Clip, waypoints, target_xy: np.ndarray, target_yaw: float,
            speed_mps: float, rng, **kw) -> Clip:
    """Walk from start's last frame through `waypoints` (N, 2) (or none) to `target_xy` facing
    `target_yaw`; a one-frame clip of the start when already there."""
    s0 = start.frame(-1)
    here = s0.trans[0, :2]
    pts = [] if waypoints is None else [np.asarray(p, float) for p in np.asarray(waypoints, float)]
    pts = [p for p in pts if np.linalg.norm(p - target_xy) > APPROACH_JOIN_M]
    path = np.array(pts + [np.asarray(target_xy, float)])
    yaw_now = float(heading_of(_root_R(s0)))
    if np.linalg.norm(target_xy - here) < MIN_WALK_M and len(pts) == 0 and \
            abs(float(wrap_angle(target_yaw - yaw_now))) < MIN_TURN_RAD:
        return s0
    if len(path) == 1:
        path = np.stack([here, path[0]])
    return walk(body, s0, path, end_yaw_rad=float(target_yaw), speed_mps=speed_mps, rng=rng, **kw)


def _root_R(c: Clip) -> np.ndarray:
    from hoigen.geometry.rotations import axis_angle_to_matrix

    return axis_angle_to_matrix(c.root_orient[-1])


def carry_waypoints(carry_path, hold_offset_xy: np.ndarray) -> np.ndarray | None:
    """Pelvis waypoints (N, 2) for the interior points of an object's carry path: each point moved
    back by the object's offset from the pelvis (body frame: lateral to the left, forward) along
    the path's local heading, so the object itself follows the path."""
    if carry_path is None:
        return None
    cp = np.asarray(carry_path, float)
    if len(cp) < 3:
        return None
    out = []
    for i in range(1, len(cp) - 1):
        d = cp[i + 1] - cp[i - 1]
        if np.linalg.norm(d) < 1e-6:
            continue
        fwd = d / np.linalg.norm(d)
        left = np.array([-fwd[1], fwd[0]])
        out.append(cp[i] - fwd * hold_offset_xy[1] - left * hold_offset_xy[0])
    return np.array(out) if out else None


def interaction_sequence(body: BodyModel, start: Clip, obj: ObjectInfo, start_t: np.ndarray, start_yaw: float,
                         goal_t: np.ndarray, goal_yaw: float, *, approach_path=None, carry_path=None,
                         speed_mps: float = 1.1, motion_speed: float = 1.0, step_away: bool = True,
                         variation: GraspVariation | None = None, rng: np.random.Generator | None = None,
                         toward_xy: np.ndarray | None = None, start_keep_out=None, goal_keep_out=None,
                         room=None) -> InteractionResult:
    """The whole interaction with one object, from `start`'s last frame (standing).

    start_t (3,), start_yaw: the object's pose now (bottom-centre, scene yaw, radians); goal_t,
    goal_yaw: where it must end up (goal_t[2] = the floor or the support top it goes on).
    approach_path (N, 2): waypoints to walk through toward the object (its last point, a standing
    point, picks the side to stand on; default: where the person is); carry_path (M, 2): the
    object's centre path from start to goal (interior points are followed while carrying).
    speed_mps: walking speed; motion_speed: speed factor of the reach / lift / put-down blocks.
    start_keep_out, goal_keep_out: shapely geometries (world) the body must not stand in at the
    pick-up and at the put-down (other furniture, the table the object goes on); room: the floor
    polygon. The side to grasp from is the one facing the approach whose standing points are
    free, else the freest. The object lands exactly at the goal pose.
    """
    variation = variation or GraspVariation()
    start_t = np.asarray(start_t, float)
    goal_t = np.asarray(goal_t, float)
    s0 = start.frame(-1)
    if toward_xy is None:
        toward_xy = np.asarray(approach_path, float)[-1] if approach_path is not None and len(approach_path) \
            else s0.trans[0, :2]
    toward = toward_local(start_t, start_yaw, toward_xy)
    grasp, stand_xy, stand_yaw = choose_grasp(body, obj, start_t, start_yaw, goal_t, goal_yaw, toward, variation,
                                              start_keep_out, goal_keep_out, room)
    waypoints = [] if approach_path is None else list(np.asarray(approach_path, float)[:-1])
    # Walk the last stretch straight at the object, so the person arrives facing it instead of
    # turning on the spot next to it.
    lead_in = stand_xy - facing_vector(stand_yaw) * LEAD_IN_M * body.height_m / 1.7
    here = s0.trans[0, :2]
    if np.linalg.norm(here - stand_xy) > 1.5 * LEAD_IN_M and \
            _clearance(lead_in, start_keep_out, room, BODY_CLEARANCE_OF_STATURE * body.height_m) >= 0.0:
        waypoints = [p for p in waypoints if np.linalg.norm(p - stand_xy) > 1.2 * LEAD_IN_M] + [lead_in]
    nav = walk_to(body, s0, np.array(waypoints) if waypoints else None, stand_xy, stand_yaw, speed_mps, rng)
    obj_R = rot_z(float(start_yaw))
    m = Manipulation(body, obj.name, obj.mesh, grasp, start_t.copy(), obj_R, speed=motion_speed)
    nav.objects[obj.name] = (np.repeat(start_t[None], nav.num_frames, 0), np.repeat(obj_R[None], nav.num_frames, 0))
    reach = m.reach(nav)
    lift = m.lift(reach)
    # Carry to the standing pose from which the object lands at the goal.
    end_xy, end_yaw, _ = grasp.standing_pose(body, goal_t, goal_yaw, goal_keep_out)
    pelvis_xy = lift.trans[-1, :2]
    fwd = facing_vector(float(heading_of(_root_R(lift))))
    left = np.array([-fwd[1], fwd[0]])
    rel = m.obj_t[:2] - pelvis_xy
    hold_offset = np.array([float(rel @ left), float(rel @ fwd)])
    carry_walk = walk_to(body, lift, carry_waypoints(carry_path, hold_offset), end_xy, end_yaw,
                         speed_mps * CARRY_SPEED_OF_WALK, rng, upper_body_hold=True)
    carry = m.carry(carry_walk)
    put = m.put_down(carry, goal_t, rot_z(float(goal_yaw)))
    release = m.release(put)
    parts = [nav, reach, lift, carry, put, release]
    if step_away:
        back_xy = release.trans[-1, :2] - facing_vector(float(heading_of(_root_R(release)))) * \
            STEP_AWAY_M * body.height_m / 1.7
        away = walk(body, release.frame(-1), np.stack([release.trans[-1, :2], back_xy]),
                    end_yaw_rad=float(heading_of(_root_R(release))), speed_mps=speed_mps, rng=rng)
        parts.append(away)
    clip = concat(parts)
    # Frame bookkeeping: concat drops each part's first frame (a copy of the previous last).
    sizes = [parts[0].num_frames] + [p.num_frames - 1 for p in parts[1:]]
    offsets = np.cumsum([0] + sizes)
    nav_end = int(offsets[1])
    grasp_frame = int(offsets[2]) - 1  # the last frame of the reach
    release_frame = int(offsets[5]) - 1  # the last frame of the put-down
    contact = {s: (grasp_frame, release_frame + 1) for s in grasp.sides}
    obj_track = clip.objects[obj.name]
    clip.objects[obj.name] = obj_track
    phases = [p for p in clip.phases if p["start"] >= nav_end - 1]
    return InteractionResult(clip, (0, nav_end), (nav_end, clip.num_frames), contact, grasp, phases)


def _clearance(xy: np.ndarray, keep_out, room, radius: float) -> float:
    """How far (metres) a standing point is from what it must avoid, minus the body radius
    (negative: in the way)."""
    from shapely.geometry import Point

    p = Point(float(xy[0]), float(xy[1]))
    c = np.inf
    if keep_out is not None and not keep_out.is_empty:
        c = min(c, keep_out.distance(p) - radius)
    if room is not None:
        c = min(c, (room.exterior.distance(p) if room.contains(p) else -room.exterior.distance(p)) - radius)
    return float(c)


def choose_grasp(body: BodyModel, obj: ObjectInfo, start_t, start_yaw: float, goal_t, goal_yaw: float,
                 toward: np.ndarray, variation: GraspVariation, start_keep_out=None, goal_keep_out=None,
                 room=None) -> tuple[Grasp, np.ndarray, float]:
    """The grasp (and the pick-up standing pose) to use: sides are tried starting from the one
    facing `toward` (object frame), turning by quarter turns, until both standing points (pick-up
    and put-down) are clear of the keep-out zones and inside the room; else the clearest."""
    # The same clearance standing_pose keeps (less a centimetre of its search step).
    radius = BODY_RADIUS_OF_STATURE * body.height_m - 0.01
    best, best_score, last_err = None, -np.inf, None
    for k in range(4):
        c, s_ = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
        t = np.array([c * toward[0] - s_ * toward[1], s_ * toward[0] + c * toward[1]])
        try:
            g = plan_grasp(body, obj.mesh, obj.size, obj.category, t, object_z_m=float(start_t[2]),
                           support_z_m=obj.support_z_m, style=variation.style, side=variation.side,
                           height_frac=variation.height_frac, finger_pitch_deg=variation.finger_pitch_deg,
                           sdf=obj.sdf)
        except ValueError as err:
            last_err = err
            continue
        xy0, yaw0, _ = g.standing_pose(body, start_t, start_yaw, start_keep_out)
        if start_keep_out is None and goal_keep_out is None and room is None:
            return g, xy0, yaw0
        xy1, _, _ = g.standing_pose(body, goal_t, goal_yaw, goal_keep_out)
        score = min(_clearance(xy0, start_keep_out, room, radius), _clearance(xy1, goal_keep_out, room, radius))
        if score >= 0.0:
            return g, xy0, yaw0
        if score > best_score:
            best, best_score = (g, xy0, yaw0), score
    if best is None:
        raise ValueError(str(last_err) if last_err else "no grasp found")
    return best


def hand_contact_phases(result: InteractionResult, offset: int = 0) -> dict[str, dict[str, list[int]]]:
    """Per hand side, the interaction's pre-contact / contact / post-contact frame ranges
    ([start, end), shifted by `offset`); a hand that never touches has only "none"."""
    a, b = result.interaction
    out = {}
    for s in SIDES:
        if s in result.contact:
            g, r = result.contact[s]
            out[s] = {"pre_contact": [a + offset, g + offset], "contact": [g + offset, r + offset],
                      "post_contact": [r + offset, b + offset]}
        else:
            out[s] = {"none": [a + offset, b + offset]}
    return out


def seconds(frames: int) -> float:
    return frames / FPS
