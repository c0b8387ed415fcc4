"""One full human-object interaction as a procedural clip: walk to a standing point facing the
object, reach and grasp, lift, carry it along a path, put it down exactly at its goal pose,
release, step away. Used by the corpus generator and by plan-driven synthesis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import functools

import numpy as np
import trimesh

from hoigen.body.skeleton import BodyModel
from hoigen.clip import Clip, concat
from hoigen.conventions import FPS, REFERENCE_HEIGHT_M, WRIST, facing_vector, yaw_of_vector
from hoigen.errors import NoGraspError
from hoigen.geometry.interpolation import minimum_jerk
from hoigen.geometry.rotations import (
    heading_yaw_from_root,
    rot_z,
    wrap_angle,
    yaw_from_matrix,
)
from hoigen.grasp.provider import GraspProvider, GraspRequest, make_grasp_provider
from hoigen.grasp.types import Grasp
from hoigen.procedural.clearance import CLEARANCE_MARGIN_M, Furniture, swing_leg_points
from hoigen.procedural.free_arms import keep_free_arms_out
from hoigen.procedural.interaction import (
    BODY_RADIUS_OF_STATURE,
    DEFAULT_POSTURE,
    REACH_OK_M,
    Manipulation,
    Stand,
    arms_depth,
    choose_posture,
    raised_side,
    solve_arms,
    stand_depths,
    stand_for_grasp,
    tip_for,
)
from hoigen.procedural.locomotion import EITHER_WAY_RAD as WALK_EITHER_WAY_RAD
from hoigen.procedural.locomotion import TURN_RADIUS_M as WALK_TURN_RADIUS_M
from hoigen.procedural.locomotion import walk
from hoigen.procedural.posture import clip_fk
from hoigen.scene.mesh import MeshSDF

# Carrying is slower than walking free.
CARRY_SPEED_OF_WALK = 0.8
# After the release the person steps back this far (metres, body of 1.70 m) before moving on.
STEP_AWAY_M = 0.3
# Approach waypoints this close to the standing point are dropped (they would make a hook).
APPROACH_JOIN_M = 0.4
PATH_ON_M = 0.5  # a person this close to a planned path is on it (the points behind are passed)
# The walk toward the object stops short of nothing: a standing point this close is not walked to.
MIN_WALK_M = 0.03
MIN_TURN_RAD = np.radians(3.0)
LEAD_IN_M = 0.5  # the last stretch of the approach, walked straight at the object
# A walk arriving more than this off the standing heading curves round into its lead-in on an arc
# of LEAD_IN_TURN_RADIUS_M, walked at walking pace (a path doubling back would stop and turn on
# the spot), or where there is no room for the arc swings LEAD_IN_SIDE_M wide of it.
LEAD_IN_MAX_TURN_RAD = np.radians(100.0)
LEAD_IN_TURN_RADIUS_M = 0.55
LEAD_IN_SIDE_M = 0.7
LEAD_IN_MAX_SWEEP_RAD = 1.5 * np.pi  # an arc round further than this is not walked
# A way into the lead-in (an arc from an earlier waypoint, a swing) that turns more than half a
# turn and this in all, from the heading the person comes with, is a loop: it is not walked.
LEAD_IN_TURN_SLACK_RAD = np.radians(20.0)
# A way to the stand whose turns (way_turn_excess: split by straight legs of TURN_HOLD_M, of a
# 1.75 m person) go more than this beyond the shortest way round is replaced by one that does not.
# (The bound on the walked motion is 90 deg; its turns are read with 1 s holds.)
TURN_EXCESS_PLAN_RAD = np.radians(45.0)
TURN_HOLD_M = 1.2
TURN_HOLD_CORNER_RAD = np.radians(30.0)
# A walk whose turns on their full radius run into each other is walked with turns this much
# tighter (locomotion.walk's room_scale), where that leaves a straight stretch between them.
TIGHT_TURN_ROOM_SCALE = 0.5
# A carry that turns the object by more than PIVOT_TURN_RAD with the pick-up and put-down stands
# less than PIVOT_MIN_WALK_M (of stature) apart pivots on the spot: another clear side is tried.
PIVOT_TURN_RAD = np.radians(90.0)
PIVOT_MIN_WALK_M = 0.55
BODY_CLEARANCE_OF_STATURE = 0.08  # a standing point this close to furniture or walls is in the way
ARM_CLEARANCE_M = 0.02  # arms reaching deeper than this into the object or furniture rule a side out
# After a pick-up this close (metres) in front of furniture, the person backs off RETREAT_M first.
RETREAT_NEAR_M = 0.08
RETREAT_M = 0.3
CARRY_CLEARANCE_M = 0.015  # a carrying walk whose body or object goes deeper into furniture is re-made (the
# bound of `hoigen eval motion` is 2 cm, measured more finely: a margin below it)
CARRY_CHECK_EVERY = 2  # frames
# A walk that goes into furniture is re-made keeping closer to its path (locomotion.walk's
# room_scale: tighter turns and corners; -1: stepping back while turning before walking straight
# off; 0: turning on the spot).
ROOM_SCALE_TRIES = (1.0, 0.5, 0.25, -1.0, 0.0)
# A carrying walk that goes into the furniture though, its object going onto a top (a goal this far
# off the floor), is tried again with the object carried at least CARRY_OVER_TOP_M above that top.
CARRY_OVER_TOP_M = 0.03
MIN_SUPPORT_TOP_M = 0.05
# A carrying walk that ends with the object inside the furniture it goes onto raises it over the
# top during its last steps, over one of these spans (seconds: _raised_on_arrival).
RAISE_ON_ARRIVAL_S = (1.0, 1.5, 2.0)
RAISE_LEAD_S = 0.8  # ... or, rising over this long, by the time it goes over the top (alongside a table)
# A carry waypoint where the pelvis path would turn further than this is left out (without_cusps).
CARRY_CUSP_TURN_RAD = np.radians(100.0)
# The score (choose_grasp's: metres of clearance, or -10 x metres too deep) of a pick-up stand no
# walk leads to: as bad as standing 5 cm too deep in furniture.
UNREACHABLE_SCORE = -0.5
# A step away that would go into furniture is made shorter: these shares of STEP_AWAY_M, tried in turn.
STEP_AWAY_SHARES = (1.0, 0.5)
# The room a hand needs beyond the face it holds to let go there (choose_grasp, hands_room_depth).
HAND_ROOM_M = 0.12
HAND_ROOM_RADIUS_M = 0.03
DETOUR_COST_M_PER_S = 0.02  # a walk into furniture: each second longer counts as this much deeper

@dataclass
class ObjectInfo:
    """What an interaction needs to know about an object: its mesh (object frame), bbox size
    (3,), catalog category, the height of its own top (object frame) if it has one, the
    mesh's MeshSDF (None: each grasp plan builds one) and its mass (kg)."""

    name: str
    category: str
    size: np.ndarray
    mesh: trimesh.Trimesh
    support_z_m: float | None = None
    sdf: MeshSDF | None = None
    mass_kg: float = 0.0

    @classmethod
    def from_geometry(cls, geom) -> ObjectInfo:
        """From a scene.objects.ObjectGeometry."""
        top = None if geom.support is None else float(geom.support.z_m)
        return cls(geom.name, geom.category, np.asarray(geom.size, float), geom.mesh, top, geom.sdf,
                   float(geom.mass_kg))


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
    """Walk from start's last frame through `waypoints` (N, 2) (or none; with_lead_in's) to
    `target_xy` facing `target_yaw`; a one-frame clip of the start when already there."""
    s0 = start.frame(-1)
    here = s0.trans[0, :2]
    pts = [] if waypoints is None else [np.asarray(p, float) for p in np.asarray(waypoints, float)]
    pts = [p for p in pts if np.linalg.norm(p - target_xy) > APPROACH_JOIN_M]
    path = np.array(pts + [np.asarray(target_xy, float)])
    yaw_now = float(heading_yaw_from_root(_root_R(s0)))
    if np.linalg.norm(target_xy - here) < MIN_WALK_M and len(pts) == 0 and \
            abs(float(wrap_angle(target_yaw - yaw_now))) < MIN_TURN_RAD:
        return s0
    if len(path) == 1:
        path = np.stack([here, path[0]])
    return walk(body, s0, path, end_yaw_rad=float(target_yaw), speed_mps=speed_mps, rng=rng, **kw)


def _ahead_of(here: np.ndarray, pts: list[np.ndarray], target_xy: np.ndarray) -> list[np.ndarray]:
    """The waypoints (each (2,)) still ahead of a person at `here` (2,) on the polyline `pts` +
    `target_xy`: those before the segment nearest to `here` are dropped (a planned path may start
    where the person was meant to be, not where they are; walking back to its start is a detour).
    A person further than PATH_ON_M from every segment has all of them ahead."""
    if not pts:
        return pts
    poly = np.array(pts + [target_xy])
    a, b = poly[:-1], poly[1:]
    ab = b - a
    u = np.clip(np.sum((here - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    dist = np.linalg.norm(a + u[:, None] * ab - here, axis=1)
    k = int(np.argmin(dist))
    if dist[k] > PATH_ON_M:  # not on the path: it is all ahead
        return pts
    return pts[k + 1:] if len(pts) > 1 or u[0] > 0.0 else pts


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


def without_cusps(here: np.ndarray, waypoints, end_xy: np.ndarray,
                  max_turn_rad: float = CARRY_CUSP_TURN_RAD) -> np.ndarray | None:
    """`waypoints` (N, 2) (or None) less each one at which the polyline from `here` through them
    to `end_xy` would turn by more than max_turn_rad (a carry path's point pulled back by the
    hold offset beside the person's start: walking to it and back is a loop), dropped one at a
    time, the sharpest first; None when none is left."""
    if waypoints is None:
        return None
    pts = np.asarray(waypoints, float).reshape(-1, 2)
    while len(pts):
        seg = np.diff(np.vstack([here, pts, end_xy]), axis=0)
        turn = np.abs(wrap_angle(np.diff(yaw_of_vector(seg))))  # at each waypoint
        short = np.linalg.norm(seg, axis=1) < 1e-9
        turn[short[:-1] | short[1:]] = 0.0  # (no heading where two points coincide)
        k = int(np.argmax(turn))
        if turn[k] <= max_turn_rad:
            break
        pts = np.delete(pts, k, axis=0)
    return pts if len(pts) else None


# --- the three parts of one step: grasp choice, navigation, interaction --------------------------


@dataclass
class Approach:
    """The grasp choice of one step: the grasp, the pelvis pose (xy (2,), scene yaw) to stand
    at for the pick-up and the posture to bend in (interaction.POSTURES)."""

    grasp: Grasp
    stand_xy: np.ndarray
    stand_yaw: float
    posture: str = DEFAULT_POSTURE


# The named parts of an interaction clip, in order; consecutive parts share their boundary frame.
INTERACTION_PARTS = ("reach", "lift", "carry", "put_down", "release", "step_away")


@dataclass
class Interaction:
    """The interaction clip of one step, from the navigation's last frame to the step-away.

    parts: name -> [first, end) frame span in the clip (INTERACTION_PARTS; "step_away" only when
    taken), consecutive parts sharing their boundary frame; grasp: the grasp used. The hands
    touch the object from the last frame of "reach" (the grasp) to the last frame of "put_down"
    (the release), both included."""

    clip: Clip
    parts: dict[str, tuple[int, int]]
    grasp: Grasp

    @property
    def grasp_frame(self) -> int:
        return self.parts["reach"][1] - 1

    @property
    def release_frame(self) -> int:
        return self.parts["put_down"][1] - 1

    @property
    def grasp_style(self) -> str:
        return self.grasp.style

    @property
    def contact(self) -> dict[str, tuple[int, int]]:
        """Per grasping side, the contact frames [grasp, release + 1)."""
        return {s: (self.grasp_frame, self.release_frame + 1) for s in self.grasp.sides}


def join_parts(named: list[tuple[str, Clip]]) -> tuple[Clip, dict[str, tuple[int, int]]]:
    """concat of clips that each start at the previous one's last frame, and each part's
    [first, end) span in the result (a part's first frame is the previous part's last)."""
    clip = concat([c for _, c in named])
    spans, first = {}, 0
    for k, (name, c) in enumerate(named):
        spans[name] = (first, first + c.num_frames)
        first += c.num_frames - 1
    return clip, spans


def choose_approach(body: BodyModel, obj: ObjectInfo, start_t, start_yaw: float, goal_t, goal_yaw: float,
                    from_xy: np.ndarray, variation: GraspVariation | None = None, *, start_keep_out=None,
                    goal_keep_out=None, room=None, provider: GraspProvider | None = None,
                    furniture: Furniture | None = None, rng: np.random.Generator | None = None,
                    swing: bool = True, reachable: Callable[[np.ndarray], bool] | None = None) -> Approach:
    """The grasp choice: which side of the object to stand at (facing the person coming from
    `from_xy`, (2,) world, if both standing points are free), with which grasp, and how to bend
    for it (a posture drawn by `rng` for the hands' height; the likeliest without one), the
    body kept out of `furniture` (the scene's other objects as they stand now). swing: a stand
    blocked straight behind the grasp may face the object from the side (stand_for_grasp).
    reachable: whether a walk leads to a standing point (choose_grasp)."""
    toward = toward_local(np.asarray(start_t, float), start_yaw, from_xy)
    grasp, stand = choose_grasp(body, obj, np.asarray(start_t, float), start_yaw, np.asarray(goal_t, float),
                                goal_yaw, toward, variation or GraspVariation(), start_keep_out, goal_keep_out,
                                room, provider=provider, furniture=furniture, rng=rng, swing=swing,
                                reachable=reachable)
    return Approach(grasp, stand.xy, stand.yaw, stand.posture)


def furniture_with(furniture: Furniture | None, obj: ObjectInfo, t, yaw: float) -> Furniture | None:
    """The furniture plus the object itself at (t, yaw): the legs and trunk stay out of what the
    hands reach for too (the knees of a squat in front of a box)."""
    if furniture is None:
        return None
    return furniture.plus(obj.name, obj.mesh, obj.sdf, t, yaw)


def _posture_for(body: BodyModel, grasp: Grasp, obj: ObjectInfo, obj_z: float,
                 rng: np.random.Generator | None) -> str:
    """The posture to reach the grasp's hands with the object's bottom at height obj_z."""
    hand_z = float(obj_z) + min(float(h.wrist_t[2]) for h in grasp.hands)
    if all(h.normal[2] > 0.7 for h in grasp.hands) and hand_z < 0.15 * body.height_m:
        # Palms down on something flat at the floor (a mat): only the half squat gets them there.
        return DEFAULT_POSTURE
    return choose_posture(body, hand_z, obj.mass_kg, rng)


def navigate(body: BodyModel, start: Clip, approach: Approach, approach_path=None, *, speed_mps: float = 1.1,
             rng: np.random.Generator | None = None, keep_out=None, room=None,
             furniture: Furniture | None = None) -> Clip:
    """The walk from `start`'s last frame through the approach path's waypoints (its last point
    is where the planner meant to stand; the approach's standing point replaces it) to the
    standing pose, the last stretch straight at the object so the person arrives facing it
    instead of turning on the spot next to it. furniture (with the object to pick up): a walk
    whose turns swing the body into it is re-made with tighter turns, and hands that swing or
    hang into it are drawn out of the way (free_arms)."""
    s0 = start.frame(-1)
    waypoints = [] if approach_path is None else list(np.asarray(approach_path, float)[:-1])
    waypoints, most = way_to_stand(body, s0.trans[0, :2], float(heading_yaw_from_root(_root_R(s0))), waypoints,
                                   approach.stand_xy, approach.stand_yaw, keep_out, room)
    clip = clear_walk(lambda scale: walk_to(body, s0, waypoints, approach.stand_xy, approach.stand_yaw, speed_mps,
                                            rng, room_scale=min(scale, most)),
                      lambda clip: walk_depths(body, furniture, clip), rng, enabled=bool(furniture))[0]
    return keep_free_arms_out(body, clip, furniture)


def clear_walk(make, depths_of, rng: np.random.Generator | None, enabled: bool = True,
               first_frames: int | None = None, before_frames: int = 0) -> tuple[Clip, float, int]:
    """A walk kept out of furniture: make(room_scale) -> Clip for each of ROOM_SCALE_TRIES (same
    random draws each time) until the walk goes no deeper (depths_of(clip) -> (T,) metres) than
    CARRY_CLEARANCE_M or than it stands at its start or end (hemmed in there, no walk does
    better); else the one of least cost: how much deeper than allowed it goes plus
    DETOUR_COST_M_PER_S for each second it takes longer than the first try (`first_frames`, if
    given: the first try of an earlier call), counting `before_frames` spent before it (back
    steps) — turning on the spot and detours are not free. Returns the walk, its cost (<= 0:
    clear) and the first try's frame count."""
    if not enabled:
        clip = make(ROOM_SCALE_TRIES[0])
        return clip, -np.inf, before_frames + len(clip.trans) if first_frames is None else first_frames
    state = None if rng is None else rng.bit_generator.state
    best = None
    for i, scale in enumerate(ROOM_SCALE_TRIES):
        if i and state is not None:
            rng.bit_generator.state = state
        clip = make(scale)
        frames = before_frames + len(clip.trans)
        if first_frames is None:
            first_frames = frames
        d = depths_of(clip)
        excess = float(d.max()) - max(CARRY_CLEARANCE_M, float(d[0]), float(d[-1]))
        if excess <= 0.0:
            return clip, excess, first_frames
        cost = excess + DETOUR_COST_M_PER_S * max(0, frames - first_frames) / FPS
        if best is None or cost < best[0]:
            best = (cost, clip)
    return best[1], best[0], first_frames


def walk_depths(body: BodyModel, furniture: Furniture | None, clip: Clip, skip_hands=()) -> np.ndarray:
    """How deep (metres, (T',)) the body (less the hands in `skip_hands`) reaches into the
    furniture during a walk, every CARRY_CHECK_EVERY frames and at the last."""
    sub = _every(clip)
    if not furniture:
        return np.full(len(sub.trans), -np.inf)
    from hoigen.procedural.clearance import body_depth

    joints, G = clip_fk(body, sub)
    return body_depth(body, furniture, joints, G, skip_hands=skip_hands)


def _every(clip: Clip) -> Clip:
    """Every CARRY_CHECK_EVERY-th frame of `clip` and its last."""
    f = np.unique(np.append(np.arange(0, len(clip.trans), CARRY_CHECK_EVERY), len(clip.trans) - 1))
    return clip.frames(f)


def with_lead_in(body: BodyModel, here: np.ndarray, waypoints, stand_xy: np.ndarray, stand_yaw: float,
                 keep_out=None, room=None, heading: float | None = None) -> np.ndarray | None:
    """The planned waypoints still ahead of `here` (N, 2) (or None), ending with a lead-in point
    LEAD_IN_M behind the standing pose (xy (2,), scene yaw), so the walk arrives along the
    standing heading instead of turning on the spot there; without it when the walk is short or
    the lead-in point is not clear of `keep_out` and inside `room`. heading: the person's scene
    yaw at `here`, if known (an arc into the lead-in may then start there). Where the way so
    chosen would turn more than TURN_EXCESS_PLAN_RAD beyond the shortest way round
    (way_turn_excess), the first clear way in the same order of preference that does not (an arc
    the other way round, from an earlier waypoint, a swing, or no lead-in) is walked instead."""
    here = np.asarray(here, float)
    stand_xy = np.asarray(stand_xy, float)
    pts = [] if waypoints is None else [np.asarray(p, float) for p in np.asarray(waypoints, float)]
    # (pruned before the lead-in is added: a swing into the lead-in ends nearer than it starts)
    pts = _ahead_of(here, pts, stand_xy)
    scale = body.height_m / REFERENCE_HEIGHT_M
    fwd = facing_vector(stand_yaw)
    lead_in = stand_xy - fwd * LEAD_IN_M * scale
    radius = BODY_CLEARANCE_OF_STATURE * body.height_m
    if np.linalg.norm(here - stand_xy) <= 1.5 * LEAD_IN_M * scale or \
            _clearance(lead_in, keep_out, room, radius) < 0.0:
        return np.array(pts) if pts else None
    pts = [p for p in pts if np.linalg.norm(p - stand_xy) > 1.2 * LEAD_IN_M * scale]
    incoming = lead_in - (pts[-1] if pts else here)
    if np.linalg.norm(incoming) <= 1e-6 or float(incoming @ fwd) >= np.cos(LEAD_IN_MAX_TURN_RAD) * \
            np.linalg.norm(incoming):
        return np.array(pts + [lead_in])
    # Arriving from in front of the standing point: curve round into the lead-in, on an arc a
    # person walks without slowing down (a tighter loop is walked in shuffling little steps,
    # which is turning on the spot), rather than doubling back. From the last waypoint, or, where
    # no clear arc starts there (it is too close to the standing point), from the one before it,
    # and so on back to where the person is. (The waypoints dropped kept the walk out of
    # something: the straight line to the arc and the arc must be clear, and it may not loop:
    # LEAD_IN_TURN_SLACK_RAD. Nor may the swing below, where the person's heading is known:
    # without either the walk arrives straight and turns the rest at the stand.)
    def clear(points: list[np.ndarray]) -> bool:
        return all(_clearance(p, keep_out, room, radius) >= 0.0 for p in points)

    def loops(k: int, way_round: list[np.ndarray]) -> bool:
        """Whether the way from starts[k] round `way_round` into the lead-in and on to the
        stand turns more than half a turn (and LEAD_IN_TURN_SLACK_RAD) in all from the heading
        the person comes into starts[k] with (from the waypoint before it, or `heading` at
        `here`; True where that is not known)."""
        path = [here] + pts
        i = len(pts) - k  # starts[k] is path[i]
        into = heading if i == 0 or np.linalg.norm(path[i] - path[i - 1]) < 1e-6 else \
            float(yaw_of_vector(path[i] - path[i - 1]))
        if into is None:
            return True
        way = np.array([path[i], *way_round, lead_in, stand_xy])
        seg = np.diff(way, axis=0)
        yaws = np.concatenate([[float(into)], yaw_of_vector(seg[np.linalg.norm(seg, axis=1) > 1e-6])])
        return float(np.abs(wrap_angle(np.diff(yaws))).sum()) > np.pi + LEAD_IN_TURN_SLACK_RAD

    def line_to(k: int, prev: np.ndarray, arc: list[np.ndarray]) -> list[np.ndarray]:
        return [] if k == 0 else [prev + (arc[0] - prev) * f for f in
                                  np.linspace(0.0, 1.0, 2 + int(np.linalg.norm(arc[0] - prev) / 0.1))]

    def swing(prev: np.ndarray, near: bool) -> np.ndarray:
        left = np.array([-fwd[1], fwd[0]])
        side = 1.0 if float((prev - stand_xy) @ left) >= 0.0 else -1.0
        return lead_in + (side if near else -side) * left * LEAD_IN_SIDE_M * scale

    starts = pts[::-1] + [here]
    if heading is None and pts:
        starts = starts[:-1]

    @functools.cache
    def arcs_from(k: int) -> list[tuple[float, list[np.ndarray]]]:
        return arrival_arcs(starts[k], stand_xy, stand_yaw, LEAD_IN_M * scale, LEAD_IN_TURN_RADIUS_M * scale)

    @functools.cache
    def arc_clear(k: int, j: int) -> bool:
        arc = arcs_from(k)[j][1]
        return clear(line_to(k, starts[k], arc) + arc)

    chosen = None
    for k in range(len(starts)):
        arcs = arcs_from(k)
        if not arcs or arcs[0][0] > LEAD_IN_MAX_SWEEP_RAD:
            continue
        arc = arcs[0][1]
        if k > 0 and loops(k, arc):
            continue
        if arc_clear(k, 0):
            chosen = pts[:len(pts) - k] + arc + [lead_in]
            break
    else:
        # No room for the arc: the old tight swing (a slower turn, but no loop the other way).
        wide = swing(starts[0], near=True)
        if _clearance(wide, keep_out, room, radius) >= 0.0 and not (heading is not None and loops(0, [wide])):
            chosen = pts + [wide, lead_in]
    if chosen is None:
        chosen = list(pts)

    def excess(way: list[np.ndarray], room_scale: float = 1.0) -> float:
        return planned_turn_excess(body, here, heading, way, stand_xy, stand_yaw, room_scale)

    if excess(chosen) <= TURN_EXCESS_PLAN_RAD:
        return np.array(chosen) if chosen else None
    # A way that turns too far (the shorter arc goes round the long way from the person's
    # heading, or two turns run into each other): the first clear one in the same order that
    # does not, else the first that does not with tighter turns (way_to_stand; this one
    # first), else arriving straight.
    ways = [chosen]
    for k in range(len(starts)):
        for j, (sweep, arc) in enumerate(arcs_from(k)):
            if sweep <= LEAD_IN_MAX_SWEEP_RAD and arc_clear(k, j):
                ways.append(pts[:len(pts) - k] + arc + [lead_in])
    for near in (True, False):
        wide = swing(starts[0], near)
        if _clearance(wide, keep_out, room, radius) >= 0.0:
            ways.append(pts + [wide, lead_in])
    for room_scale in (1.0, TIGHT_TURN_ROOM_SCALE):
        for way in ways:
            if excess(way, room_scale) <= TURN_EXCESS_PLAN_RAD:
                return np.array(way) if way else None
    # (Arriving straight and turning the rest at the stand comes last: that turn is on the spot.
    # Where no way turns within the limit, the first stays: a way that merely turns less by this
    # reckoning, a swing behind the person, is walked turning on the spot at its start.)
    if excess(pts) <= TURN_EXCESS_PLAN_RAD:
        return np.array(pts) if pts else None
    return np.array(chosen) if chosen else None


def way_to_stand(body: BodyModel, here: np.ndarray, heading: float, waypoints, stand_xy: np.ndarray,
                 stand_yaw: float, keep_out=None, room=None) -> tuple[np.ndarray | None, float]:
    """The waypoints of a walk from `here` (the person's scene yaw: heading) to a standing pose
    (with_lead_in's), and the most room_scale (locomotion.walk's) to walk them with: 1, or
    TIGHT_TURN_ROOM_SCALE where their turns on the full radius go beyond the shortest way round
    (they run into each other) and on the tighter radius they do not (a straight stretch holds
    the heading between them)."""
    pts = with_lead_in(body, here, waypoints, stand_xy, stand_yaw, keep_out, room, heading=heading)
    way = [] if pts is None else list(pts)
    if planned_turn_excess(body, here, heading, way, stand_xy, stand_yaw) <= TURN_EXCESS_PLAN_RAD or \
            planned_turn_excess(body, here, heading, way, stand_xy, stand_yaw, TIGHT_TURN_ROOM_SCALE) > \
            TURN_EXCESS_PLAN_RAD:
        return pts, 1.0
    return pts, TIGHT_TURN_ROOM_SCALE


def planned_turn_excess(body: BodyModel, here: np.ndarray, heading: float | None, waypoints, stand_xy: np.ndarray,
                        stand_yaw: float, room_scale: float = 1.0) -> float:
    """way_turn_excess of a walk from `here` through `waypoints` to a standing pose, for this
    body (its stature scales TURN_HOLD_M and the walk's turning radius) walked at `room_scale`."""
    scale = body.height_m / REFERENCE_HEIGHT_M
    way = np.array([np.asarray(here, float), *(np.asarray(p, float) for p in waypoints), np.asarray(stand_xy, float)])
    return way_turn_excess(way, heading, stand_yaw, TURN_HOLD_M * scale, WALK_TURN_RADIUS_M * scale * room_scale)


def way_turn_excess(way: np.ndarray, heading: float | None, end_yaw: float | None, hold_m: float,
                    turn_radius_m: float = 0.0) -> float:
    """The most (radians) a walk along the polyline `way` (N, 2), setting off with `heading`
    (scene yaw; None: along its first leg) and ending with `end_yaw` (None: along its last leg),
    turns beyond the shortest way round, its turns counted as a walk along it would make them:
    one ends on a straight leg that holds the heading for hold_m, the next starting from that
    leg's heading; a leg is shortened by the arc (of turn_radius_m) the walk turns on into it from
    the standing start and by the rounding of its corners (the same radius, half the corner each
    end), and a leg meeting the one before at under TURN_HOLD_CORNER_RAD is the same hold (a walk
    drifts through such a corner: the turn after it counts from before it). Each turn is counted
    over the whole range of headings it sweeps (a walk rounds off a short reversal). A way that
    sets off nearly straight behind the person is read from its first leg (locomotion.walk turns
    into it whichever way round turns less in one go)."""
    seg = np.diff(np.asarray(way, float), axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    keep = lengths > 1e-6
    yaws = [float(y) for y in yaw_of_vector(seg[keep])]
    lengths = list(lengths[keep])
    if heading is not None and yaws and abs(float(wrap_angle(yaws[0] - heading))) > np.pi - WALK_EITHER_WAY_RAD:
        heading = None  # setting off straight behind: the walk turns the way round that turns less
    if heading is not None:
        yaws, lengths = [float(heading)] + yaws, [0.0] + lengths
    if end_yaw is not None:
        yaws, lengths = yaws + [float(end_yaw)], lengths + [0.0]
    corners = [abs(float(wrap_angle(yaws[i] - yaws[i - 1]))) if i else 0.0 for i in range(len(yaws))]
    worst, h, lo, hi = 0.0, 0.0, 0.0, 0.0
    held = True  # the heading is held (standing at the start, or on a straight leg)
    for i in range(1, len(yaws)):
        h += float(wrap_angle(yaws[i] - yaws[i - 1]))
        lo, hi = min(lo, h), max(hi, h)
        sweep = hi - lo
        worst = max(worst, 2.0 * sweep - 2.0 * np.pi if sweep > np.pi else 0.0)
        after = corners[i + 1] if i + 1 < len(yaws) else 0.0
        straight = lengths[i] - turn_radius_m * (corners[i] * (1.0 if i == 1 and heading is not None else 0.5)
                                                 + 0.5 * after)
        hold = straight >= hold_m
        if hold and not (held and corners[i] < TURN_HOLD_CORNER_RAD):
            h, lo, hi = 0.0, 0.0, 0.0  # the turn ends on this leg; the next starts from its heading
        held = hold or (held and corners[i] < TURN_HOLD_CORNER_RAD)
    return worst


def arrival_arcs(prev: np.ndarray, stand_xy: np.ndarray, stand_yaw: float, lead_in_m: float, radius_m: float
                 ) -> list[tuple[float, list[np.ndarray]]]:
    """The ways (each a sweep and a list of (2,) waypoints) from `prev` into the lead-in point lead_in_m behind
    a standing pose (xy, scene yaw), arriving along the standing heading, shortest first: turning
    left and turning right, each a straight line from prev tangent to a circle of `radius_m`
    through the lead-in point, then that circle's arc (sampled every 30 degrees, the lead-in point
    itself not included), each with how far its arc turns (radians); none round a circle that
    prev is inside."""
    prev = np.asarray(prev, float)
    fwd = facing_vector(stand_yaw)
    left = np.array([-fwd[1], fwd[0]])
    end = np.asarray(stand_xy, float) - fwd * lead_in_m
    found = []
    for sense in (1.0, -1.0):  # +1: the circle on the left, turning counter-clockwise
        c = end + sense * left * radius_m
        v = prev - c
        d = float(np.linalg.norm(v))
        if d <= radius_m * (1.0 + 1e-6):
            continue
        beta, alpha = float(np.arctan2(v[1], v[0])), float(np.arccos(radius_m / d))
        phi_end = float(np.arctan2(*(end - c)[::-1]))
        best = None
        for phi in (beta + alpha, beta - alpha):
            t = c + radius_m * np.array([np.cos(phi), np.sin(phi)])
            vel = sense * np.array([-np.sin(phi), np.cos(phi)])  # the arc's heading at t
            if float((t - prev) @ vel) <= 0.0:
                continue
            sweep = float((sense * (phi_end - phi)) % (2.0 * np.pi))
            length = float(np.linalg.norm(t - prev)) + radius_m * sweep
            if best is None or length < best[0]:
                best = (length, c, phi, sweep, sense)
        if best is not None:
            found.append(best)
    ways = []
    for _, c, phi, sweep, sense in sorted(found, key=lambda b: b[0]):
        n = int(np.ceil(sweep / np.radians(30.0)))
        ways.append((sweep, [c + radius_m * np.array([np.cos(a), np.sin(a)])
                             for a in phi + sense * sweep * np.arange(n) / max(n, 1)]))
    return ways


def interact(body: BodyModel, start: Clip, obj: ObjectInfo, approach: Approach, start_t, start_yaw: float,
             goal_t, goal_yaw: float, *, carry_path=None, speed_mps: float = 1.1, motion_speed: float = 1.0,
             step_away: bool = True, rng: np.random.Generator | None = None, goal_keep_out=None,
             furniture: Furniture | None = None, route=None, room=None) -> Interaction:
    """Reach and grasp the object from `start`'s last frame (standing at the approach's pose),
    lift it, carry it along `carry_path` (the object's centre path; its interior points are
    followed) to the standing pose from which it lands exactly at the goal, put it down, release
    and (step_away) step back. route(from_xy, to_xy) -> (N, 2) waypoints or None, if given, plans
    the carry walk around the scene as it is (else the carry path's interior points are followed).
    Free hands (before the grasp, after the release) that go into the furniture are drawn out of
    the way (free_arms). room: the floor polygon the carry's lead-in into the stand stays inside."""
    start_t = np.asarray(start_t, float)
    goal_t = np.asarray(goal_t, float)
    grasp = approach.grasp
    m = Manipulation(body, obj.name, obj.mesh, grasp, start_t.copy(), rot_z(float(start_yaw)), speed=motion_speed,
                     posture=approach.posture, furniture=furniture, sdf=obj.sdf)
    m.tip = tip_for(body, obj.mesh, grasp, start_t, obj.mass_kg, float(goal_t[2]))
    held_kg = obj.mass_kg * (m.tip.load if m.tip is not None else 1.0)  # what the hands carry
    reach = m.reach(start)
    end = stand_for_grasp(grasp, body, goal_t, goal_yaw, goal_keep_out,
                          furniture_with(furniture, obj, goal_t, goal_yaw),
                          _posture_for(body, grasp, obj, float(goal_t[2]), rng))
    end_xy, end_yaw = end.xy, end.yaw

    def carried(m: Manipulation, lifted: Clip) -> tuple[float, Clip, Clip]:
        # Standing close in front of furniture (the table the object came off), step back with
        # the object before turning away, so the legs do not sweep through it; if the walk off
        # still brushes the furniture (body or the carried object), back off further and walk
        # again. Returns the least cost (<= 0: clear), the lift (with any back steps), the walk.
        best = None
        first = None
        for extra in (0.0, 1.0, 2.0):
            back = _retreat(body, lifted, furniture, speed_mps * CARRY_SPEED_OF_WALK, rng, held_kg,
                            force_m=extra * RETREAT_M)
            start_clip = concat([lifted, m.carry(back)]) if back is not None else lifted
            for wide in (False, True):
                walk_clip, cost, first = clear_walk(
                    lambda scale, c=start_clip, w=wide: _carry_walk(
                        body, m, c, carry_path, route, end_xy, end_yaw, goal_keep_out, speed_mps * CARRY_SPEED_OF_WALK,
                        rng, held_kg, wide=w, room_scale=scale, room=room),
                    lambda clip: _carry_depths(body, m, furniture, clip), rng, enabled=bool(furniture),
                    first_frames=first, before_frames=len(start_clip.trans) - len(lifted.trans))
                if best is None or cost < best[0]:
                    best = (cost, start_clip, walk_clip)
                if cost <= 0.0 or route is None:
                    break
            if best[0] <= 0.0:
                break
        return best

    before_lift = replace(m)
    best = carried(m, m.lift(reach))
    if best[0] > 0.0 and goal_t[2] > MIN_SUPPORT_TOP_M:
        # Carried low, it (or the body) goes into something: going onto a top (a table), carry it
        # with its bottom above that top, so that it does not run into the top's edge as the
        # person walks up to it.
        high = replace(before_lift)
        other = carried(high, high.lift(reach, over_z=float(goal_t[2]) + CARRY_OVER_TOP_M))
        if other[0] < best[0]:
            best, m = other, high
    _, lift, carry_walk = best
    if goal_t[2] > MIN_SUPPORT_TOP_M and furniture:
        carry_walk = _raised_on_arrival(body, m, furniture, carry_walk, float(goal_t[2]) + CARRY_OVER_TOP_M)
    carry = m.carry(m.tucked_on_arrival(carry_walk))
    m.posture = end.posture
    put = m.put_down(carry, goal_t, rot_z(float(goal_yaw)))
    release = m.release(put)
    named = [("reach", reach), ("lift", lift), ("carry", carry), ("put_down", put), ("release", release)]
    if step_away:
        away = _step_away(body, release, speed_mps, rng, furniture_with(furniture, obj, goal_t, goal_yaw))
        if away is not None:
            named.append(("step_away", away))
    clip, parts = join_parts(named)
    inter = Interaction(clip, parts, grasp)
    # the object is in the way of the free hands too until it is grasped and once it is let go
    g, r = inter.grasp_frame, inter.release_frame + 1
    spans = [(0, g, furniture_with(furniture, obj, start_t, start_yaw)), (g, r, furniture),
             (r, clip.num_frames, furniture_with(furniture, obj, goal_t, goal_yaw))]
    return replace(inter, clip=keep_free_arms_out(body, clip, spans, inter.contact))


def _raised_on_arrival(body: BodyModel, m: Manipulation, furniture: Furniture, walk_clip: Clip, over_z: float) -> Clip:
    """A carrying walk whose object ends inside the furniture it goes onto (a box carried below a
    sideboard's top, walked up to it: its far side and the fingers beside it in the sideboard's
    front) with the hands raised over its last steps so that the object's bottom ends at `over_z`
    (above that top), as people lift a box onto a shelf while they step up to it: the raise of
    RAISE_ON_ARRIVAL_S that keeps the body and the object out best, if it does better than none
    and the arms reach. walk_clip: the walk made with the upper body holding; frames unchanged."""
    T = walk_clip.num_frames
    spans = [n for n in (min(T - 1, int(round(s * FPS))) for s in RAISE_ON_ARRIVAL_S) if n >= 2]
    if not spans:
        return walk_clip
    # (into it on the way up to it, too: a monitor's corner in a table's edge a step before the end)
    tail = walk_clip.frames(slice(T - spans[0], T))
    if float(_carry_depths(body, m, furniture, tail).max()) <= CLEARANCE_MARGIN_M:
        return walk_clip
    obj_t, _ = m.attached_object(walk_clip.frame(-1))
    rise = over_z - float(obj_t[0, 2])
    if rise <= 0.0:
        return walk_clip
    depths = _carry_depths(body, m, furniture, walk_clip)
    best, best_depth = walk_clip, float(depths.max())
    # ... or raised before it goes over the top for the rest of the walk (walking alongside a table)
    ramps = {n: n for n in spans}  # frames over which each span's raise rises (then holds)
    inside = depths > CLEARANCE_MARGIN_M
    if inside[-1]:
        first = len(inside) - int(np.argmin(inside[::-1])) if not inside.all() else 0
        over = (T - 1) * (len(inside) - first) // max(1, len(inside) - 1) + 1
        lead = int(round(RAISE_LEAD_S * FPS))
        n = min(T - 1, over + lead)
        if n > lead:
            spans.append(n)
            ramps[n] = n - over if n - over >= 2 else n
    # (the wrists where the walk holds them, over the longest span; the shorter ones its tail)
    joints, G = clip_fk(body, walk_clip.frames(slice(T - max(spans), T)))
    for n in spans:
        last = walk_clip.frames(slice(T - n, T))
        up = minimum_jerk(np.clip(np.arange(n) / max(1, ramps[n] - 1), 0.0, 1.0)) * rise
        targets = {sd: (joints[-n:, WRIST[sd]] + up[:, None] * np.array([0.0, 0.0, 1.0]), G[-n:, WRIST[sd]])
                   for sd in m.grasp.sides}
        sol, err = solve_arms(body, last.trans, last.root_orient, last.pose_body, last.pose_hand, targets)
        if float(err.max()) >= REACH_OK_M:
            continue
        pose_body = walk_clip.pose_body.copy()
        pose_body[T - n:] = sol
        raised = replace(walk_clip, pose_body=pose_body)
        d = float(_carry_depths(body, m, furniture, raised).max())
        if d < best_depth - 1e-4:
            best, best_depth = raised, d
    return best


def _carry_walk(body: BodyModel, m: Manipulation, start: Clip, carry_path, route, end_xy, end_yaw, keep_out,
                speed_mps: float, rng, mass_kg: float, wide: bool = False, room_scale: float = 1.0,
                room=None) -> Clip:
    """The carrying walk from `start`'s last frame to the put-down stand (end_xy, end_yaw): along
    the route (if given) or the carry path's interior points, with a lead-in. route(from, to,
    clearance) -> waypoints or None; wide: the route keeps the pelvis as far from obstacles as
    the carried object reaches from it (its offset plus its radius), where such a route exists."""
    pelvis_xy = start.trans[-1, :2]
    fwd = facing_vector(float(heading_yaw_from_root(_root_R(start))))
    left = np.array([-fwd[1], fwd[0]])
    obj_t = m.attached_object(start.frame(-1))[0][0]
    rel = obj_t[:2] - pelvis_xy
    hold_offset = np.array([float(rel @ left), float(rel @ fwd)])
    planned = without_cusps(pelvis_xy, carry_waypoints(carry_path, hold_offset), end_xy)
    if route is not None:
        reach = None
        if wide:
            radius = float(np.linalg.norm(np.asarray(m.mesh.vertices, float)[:, :2], axis=1).max())
            reach = float(np.linalg.norm(rel)) + radius + CLEARANCE_MARGIN_M
        pts = route(pelvis_xy, end_xy, reach)
        if pts is not None:
            planned = pts[1:-1] if len(pts) > 2 else None
    carry_pts, most = way_to_stand(body, pelvis_xy, float(heading_yaw_from_root(_root_R(start))), planned, end_xy,
                                   end_yaw, keep_out, room)
    return walk_to(body, start, carry_pts, end_xy, end_yaw, speed_mps, rng, upper_body_hold=True,
                   carry_mass_kg=mass_kg, room_scale=min(room_scale, most))


def _carry_depths(body: BodyModel, m: Manipulation, furniture: Furniture | None, walk: Clip) -> np.ndarray:
    """How deep (metres, (T',)) the body (less the holding hands) or the carried object (its
    clearance.surface_points) reaches into the furniture during a carrying walk (frames as
    walk_depths)."""
    from hoigen.procedural.clearance import object_depth, surface_points

    d_body = walk_depths(body, furniture, walk, skip_hands=m.grasp.sides)
    if not furniture:
        return d_body
    obj_t, obj_R = m.attached_object(_every(walk))
    d_obj = object_depth(furniture, surface_points(m.mesh), obj_t, obj_R)
    return np.maximum(d_body, d_obj)


def _retreat(body: BodyModel, start: Clip, furniture: Furniture | None, speed_mps: float, rng,
             carry_mass_kg: float, force_m: float = 0.0) -> Clip | None:
    """Back steps (holding what the upper body holds) from `start`'s last frame when a walking
    leg would come within RETREAT_NEAR_M of the furniture (or `force_m` further back anyway);
    None when there is room to walk off."""
    if not furniture:
        return None
    s0 = start.frame(-1)
    yaw = float(heading_yaw_from_root(_root_R(s0)))
    here = s0.trans[0, :2]
    legs, radius = swing_leg_points(body)
    pts = legs @ rot_z(yaw).T + np.array([here[0], here[1], 0.0])
    if force_m <= 0.0 and float(furniture.depth(pts, radius).max()) < -RETREAT_NEAR_M:
        return None
    dist = max(RETREAT_M, force_m)
    for frac in (1.0, 0.5):  # only as far back as there is room (a chair behind)
        back = here - facing_vector(yaw) * frac * dist * body.height_m / REFERENCE_HEIGHT_M
        if stand_depths(body, furniture, back[None], yaw, np.zeros(1), DEFAULT_POSTURE, arriving=False)[0] <= CLEARANCE_MARGIN_M:
            return walk(body, s0, np.stack([here, back]), end_yaw_rad=yaw, speed_mps=speed_mps, rng=rng,
                        upper_body_hold=True, carry=tuple(s0.objects), carry_mass_kg=carry_mass_kg)
    return None


def interaction_sequence(body: BodyModel, start: Clip, obj: ObjectInfo, start_t: np.ndarray, start_yaw: float,
                         goal_t: np.ndarray, goal_yaw: float, *, approach_path=None, carry_path=None,
                         speed_mps: float = 1.1, motion_speed: float = 1.0, step_away: bool = True,
                         variation: GraspVariation | None = None, rng: np.random.Generator | None = None,
                         toward_xy: np.ndarray | None = None, start_keep_out=None, goal_keep_out=None,
                         room=None, provider: GraspProvider | None = None,
                         furniture: Furniture | None = None, route=None) -> InteractionResult:
    """The whole interaction with one object, from `start`'s last frame (standing): the grasp
    choice, the navigation and the interaction of one step in one clip (the corpus' unit).

    start_t (3,), start_yaw: the object's pose now (bottom-centre, scene yaw, radians); goal_t,
    goal_yaw: where it must end up (goal_t[2] = the floor or the support top it goes on).
    approach_path (N, 2): waypoints to walk through toward the object (its last point, a standing
    point, picks the side to stand on; default: where the person is); carry_path (M, 2): the
    object's centre path from start to goal (interior points are followed while carrying).
    speed_mps: walking speed; motion_speed: speed factor of the reach / lift / put-down blocks.
    start_keep_out, goal_keep_out: shapely geometries (world) the body must not stand in at the
    pick-up and at the put-down (other furniture, the table the object goes on); room: the floor
    polygon; furniture: the other objects (clearance.Furniture) the body stays out of while
    walking, reaching and putting down; route(from_xy, to_xy, clearance=None, carrying=True) ->
    (N, 2) waypoints or None, if given, plans the walk to the object (carrying=False) and the
    carry around the scene (see interact). The side to grasp from is the one facing the approach
    whose standing points are free, else the freest. The object lands exactly at the goal pose.
    """
    s0 = start.frame(-1)
    here = s0.trans[0, :2]
    if toward_xy is None:
        toward_xy = np.asarray(approach_path, float)[-1] if approach_path is not None and len(approach_path) \
            else here

    @functools.cache
    def walk_to_stand(x: float, y: float):
        return route(here, np.array([x, y]), carrying=False)

    reachable = None if route is None else (lambda xy: walk_to_stand(*map(float, xy)) is not None)
    approach = choose_approach(body, obj, start_t, start_yaw, goal_t, goal_yaw, toward_xy, variation,
                               start_keep_out=start_keep_out, goal_keep_out=goal_keep_out, room=room,
                               provider=provider, furniture=furniture, rng=rng, reachable=reachable)
    if route is not None:
        planned = walk_to_stand(*map(float, approach.stand_xy))
        approach_path = planned if planned is not None else approach_path
    nav = navigate(body, s0, approach, approach_path, speed_mps=speed_mps, rng=rng, keep_out=start_keep_out,
                   room=room, furniture=furniture_with(furniture, obj, start_t, start_yaw))
    inter = interact(body, nav, obj, approach, start_t, start_yaw, goal_t, goal_yaw, carry_path=carry_path,
                     speed_mps=speed_mps, motion_speed=motion_speed, step_away=step_away, rng=rng,
                     goal_keep_out=goal_keep_out, furniture=furniture, route=route, room=room)
    clip = concat([nav, inter.clip])
    nav_end = nav.num_frames
    shift = nav_end - 1  # interaction frame i is clip frame shift + i
    contact = {s: (g + shift, r + shift) for s, (g, r) in inter.contact.items()}
    phases = [p for p in clip.phases if p["start"] >= nav_end - 1]
    return InteractionResult(clip, (0, nav_end), (nav_end, clip.num_frames), contact, inter.grasp, phases)


def _step_away(body: BodyModel, release: Clip, speed_mps: float, rng: np.random.Generator | None,
               furniture: Furniture | None) -> Clip | None:
    """The step back from the object let go of: STEP_AWAY_M straight back, else (stepping back
    into furniture: a table behind) the largest of STEP_AWAY_SHARES of it that keeps the body no
    deeper in the furniture than CARRY_CLEARANCE_M or than it stands at the release; None when
    none does (the person stays where they are)."""
    heading = float(heading_yaw_from_root(_root_R(release)))
    here = release.trans[-1, :2]
    full = STEP_AWAY_M * body.height_m / REFERENCE_HEIGHT_M
    state = None if rng is None else rng.bit_generator.state
    for k, share in enumerate(STEP_AWAY_SHARES):
        if k and state is not None:
            rng.bit_generator.state = state  # the same draws for every try
        back_xy = here - facing_vector(heading) * full * share
        away = walk(body, release.frame(-1), np.stack([here, back_xy]), end_yaw_rad=heading, speed_mps=speed_mps,
                    rng=rng)
        if not furniture:
            return away
        d = walk_depths(body, furniture, away)
        if float(d.max()) <= max(CARRY_CLEARANCE_M, float(d[0])):
            return away
    if state is not None:
        rng.bit_generator.state = state
    return None


def hands_room_depth(grasp: Grasp, furniture: Furniture, obj_t, obj_yaw: float) -> float:
    """How deep (metres) the room a hand needs to let go of the object at (obj_t, obj_yaw) reaches
    into `furniture`: spheres of HAND_ROOM_RADIUS_M from each palm out along its face's normal
    for HAND_ROOM_M (the hand's thickness and the way it leaves)."""
    R = rot_z(float(obj_yaw))
    steps = np.linspace(HAND_ROOM_RADIUS_M, HAND_ROOM_M, 6)
    worst = -np.inf
    for h in grasp.hands:
        palm = np.asarray(obj_t, float) + R @ np.asarray(h.wrist_t, float)
        n = R @ np.asarray(h.normal, float)
        worst = max(worst, float(furniture.depth(palm + steps[:, None] * n, HAND_ROOM_RADIUS_M).max()))
    return worst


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
                 room=None, provider: GraspProvider | None = None, furniture: Furniture | None = None,
                 rng: np.random.Generator | None = None, swing: bool = True,
                 reachable: Callable[[np.ndarray], bool] | None = None) -> tuple[Grasp, Stand]:
    """The grasp (and the pick-up Stand) to use: sides are tried starting from the one
    facing `toward` (object frame), turning by quarter turns, until both standing points (pick-up
    and put-down) are clear of the keep-out zones, inside the room, and the body bent there stays
    out of `furniture`, and the pick-up stand is `reachable` (xy (2,) -> whether a walk leads
    there, if given); else the clearest (an unreachable stand counts as UNREACHABLE_SCORE).
    provider: who plans the grasp from each side (default: the rule-based one); NoGraspError when
    no side can be grasped. rng: draws the pick-up posture (interaction.choose_posture)."""
    provider = provider or make_grasp_provider("rule")
    # The same clearance standing_pose keeps (less a centimetre of its search step).
    radius = BODY_RADIUS_OF_STATURE * body.height_m - 0.01
    best, best_score, last_err = None, (-np.inf, -np.inf), None
    posture = None
    # The furniture plus the object itself, at the pick-up and at the goal (the same for every side).
    around0 = furniture_with(furniture, obj, start_t, start_yaw)
    around1 = furniture_with(furniture, obj, goal_t, goal_yaw)
    quarter_turns = ((np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)) for k in range(4))
    turned = [np.array([c * toward[0] - s_ * toward[1], s_ * toward[0] + c * toward[1]]) for c, s_ in quarter_turns]
    turned_round = abs(float(wrap_angle(goal_yaw - start_yaw))) > PIVOT_TURN_RAD
    pivot = None
    back = raised_side(obj.mesh, obj.size, obj.support_z_m)
    if back is not None:  # a chair is held by its backrest from behind it first (if that side is clear)
        first = int(np.argmax([t @ back.direction for t in turned]))
        turned = [turned[first]] + turned[:first] + turned[first + 1:]
    for t in turned:
        request = GraspRequest(obj.mesh, obj.size, obj.category, t, object_z_m=float(start_t[2]),
                               support_z_m=obj.support_z_m, style=variation.style, side=variation.side,
                               height_frac=variation.height_frac, finger_pitch_deg=variation.finger_pitch_deg,
                               sdf=obj.sdf)
        try:
            g = provider.grasp(body, request)
        except NoGraspError as err:
            last_err = err
            continue
        if posture is None:  # drawn once, so that the draw does not depend on the side tried
            posture = _posture_for(body, g, obj, float(start_t[2]), rng)
        st0 = stand_for_grasp(g, body, start_t, start_yaw, start_keep_out, around0, posture, swing)
        st1 = None
        if start_keep_out is None and goal_keep_out is None and room is None and not furniture:
            # Nothing around but the object itself: the side is ruled out only by arms that would
            # pass through it (a chair's seat held from its side, an arm through the backrest).
            score, tie = 0.0, 0.0
            check_arms = True
        else:
            st1 = stand_for_grasp(g, body, goal_t, goal_yaw, goal_keep_out, around1, posture, swing)
            # With the furniture known in 3D its stand depths decide; the flat keep-out only without it.
            k0, k1 = (None, None) if furniture is not None else (start_keep_out, goal_keep_out)
            score = min(_clearance(st0.xy, k0, room, radius), _clearance(st1.xy, k1, room, radius),
                        -max(st0.depth_m - CLEARANCE_MARGIN_M, st1.depth_m - CLEARANCE_MARGIN_M, 0.0) * 10.0)
            # Ties (the put-down stand as deep for every side) go to the side whose other stand is
            # clearer: the pick-up need not be made worse for a put-down that no side improves.
            tie = -(max(st0.depth_m - CLEARANCE_MARGIN_M, 0.0) + max(st1.depth_m - CLEARANCE_MARGIN_M, 0.0))
            check_arms = score >= 0.0 and furniture is not None
        if check_arms:
            arms = arms_depth(body, g, st0, around0, start_t, start_yaw)
            score = min(score, -max(arms - ARM_CLEARANCE_M, 0.0) * 10.0)
        if furniture and score >= 0.0:
            # A hand on a face that ends up against furniture has no room to let go (a box set
            # down 10 cm from a door, held by the face toward it: the arm goes into the door).
            score = min(score, -max(hands_room_depth(g, furniture, goal_t, goal_yaw), 0.0) * 10.0)
        if reachable is not None and score > UNREACHABLE_SCORE and not reachable(st0.xy):
            # Hemmed in by furniture (between two chairs at a table): no walk leads there but
            # one through what is in the way.
            score = UNREACHABLE_SCORE
        if score >= 0.0:
            if turned_round and st1 is None:
                st1 = stand_for_grasp(g, body, goal_t, goal_yaw, goal_keep_out, around1, posture, swing)
            if not turned_round or np.linalg.norm(st1.xy - st0.xy) >= PIVOT_MIN_WALK_M * body.height_m:
                return g, st0
            # The carry turns the object round about a point near this side's stands: it would
            # be pivoted on the spot there; a clear side whose stands are a walk apart is
            # looked for first.
            pivot = pivot or (g, st0)
            continue
        key = (round(score, 6), tie)
        if key > best_score:
            best, best_score = (g, st0), key
    if pivot is not None:
        return pivot
    if best is None:
        raise NoGraspError(str(last_err) if last_err else "no grasp found")
    return best
