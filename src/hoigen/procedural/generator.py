"""The procedural generator behind the synthesis interface (hoigen.synthesis.Generator): for each
plan step, the grasp choice (which side to stand at, through a grasp provider), the walk there,
and the interaction blocks (reach, lift, carry, put down, release, step away).
"""

from __future__ import annotations

import numpy as np

from hoigen.clip import Clip
from hoigen.grasp.provider import make_grasp_provider
from hoigen.procedural.clearance import Furniture, Obstacle, wall_obstacles
from hoigen.procedural.posture import standing_state
from hoigen.procedural.sequence import (
    Approach,
    Interaction,
    ObjectInfo,
    choose_approach,
    furniture_with,
    interact,
    navigate,
)


class ProceduralGenerator:
    """Rule-based motion on the default (or SMPL-X) body; `seed` varies walking style and speeds.

    grasp_provider: the name of the grasp provider (hoigen.grasp) that plans each grasp."""

    name = "procedural"

    def __init__(self, scene, body, seed: int = 0, grasp_provider: str = "rule", stand_swing: bool = True):
        self.scene = scene
        self.stand_swing = stand_swing  # stands blocked straight behind a grasp may face the object from the side
        self.body = body
        self.rng = np.random.default_rng(seed)
        self.provider = make_grasp_provider(grasp_provider)
        self._walks: dict = {}  # this step's walks to standing points (_walk_path), by (task, from, to)

    def start(self) -> Clip:
        """The person standing at the scene's human start."""
        human = self.scene.human
        return standing_state(self.body, np.asarray(human.position, float), human.yaw_rad)

    def approach(self, state: Clip, task) -> Approach:
        """Which side of the object to stand at, with which grasp: the side facing the end of the
        planned approach path (else where the person is), if both standing points are free and a
        walk around the scene as it is now leads to the pick-up one."""
        path = task.approach_path
        here = state.trans[-1, :2]
        from_xy = path[-1] if path is not None and len(path) else here
        return choose_approach(self.body, ObjectInfo.from_geometry(task.geometry), task.start_t, task.start_yaw,
                               task.goal_t, task.goal_yaw, from_xy, start_keep_out=task.keep_out,
                               goal_keep_out=task.keep_out, room=task.room, provider=self.provider,
                               furniture=furniture_of(task), rng=self.rng, swing=self.stand_swing,
                               reachable=lambda xy: self._walk_path(here, xy, task) is not None)

    def navigate(self, state: Clip, task, approach: Approach) -> Clip:
        """The walk to the approach's standing point, re-planned around the scene as it is now
        (objects already moved included) from where the person really is; the planned approach
        path when no such walk is found."""
        path = self._walk_path(state.trans[-1, :2], approach.stand_xy, task)
        furniture = furniture_with(furniture_of(task), ObjectInfo.from_geometry(task.geometry), task.start_t,
                                   task.start_yaw)
        return navigate(self.body, state, approach, task.approach_path if path is None else path, rng=self.rng,
                        keep_out=task.keep_out, room=task.room, furniture=furniture)

    def _walk_path(self, from_xy, to_xy, task, carrying: bool = False, clearance: float | None = None):
        """A walk around the scene as it is at this step (A*, planner.paths.walk_path); carrying:
        without the carried object, with room for it in front (or `clearance` metres from every
        obstacle: the carried object's reach from the pelvis); None where there is no such walk."""
        from hoigen.planner.paths import CARRY_MARGIN_M, HUMAN_RADIUS_M, walk_path
        from hoigen.planner.solver import Pose

        key = None if carrying else (id(task), *(round(float(v), 9) for v in (*from_xy[:2], *to_xy[:2])))
        if key is not None and key in self._walks:  # (the approach's reachability check made it already)
            return self._walks[key]

        def pose(t, yaw):
            p = [float(v) for v in t][:3]
            return Pose(tuple(p + [0.0] * (3 - len(p))), float(yaw))

        poses = {o.name: pose(o.position, o.yaw_rad) for o in self.scene.objects}
        for g, t, yaw in task.others:
            poses[g.name] = pose(t, yaw)
        poses[task.object] = pose(task.start_t, task.start_yaw)
        if carrying:
            radius = max(HUMAN_RADIUS_M + CARRY_MARGIN_M, clearance or 0.0)
            return walk_path(self.scene, poses, from_xy, to_xy, radius, exclude=(task.object,))
        if not self._walks or next(iter(self._walks))[0] != key[0]:
            self._walks = {}  # (only this step's walks are asked for again)
        self._walks[key] = walk_path(self.scene, poses, from_xy, to_xy)
        return self._walks[key]

    def interact(self, state: Clip, task, approach: Approach) -> Interaction:
        return interact(self.body, state, ObjectInfo.from_geometry(task.geometry), approach, task.start_t,
                        task.start_yaw, task.goal_t, task.goal_yaw, carry_path=task.carry_path, rng=self.rng,
                        goal_keep_out=task.keep_out, furniture=furniture_of(task), room=task.room,
                        route=lambda a, b, clearance=None: self._walk_path(a, b, task, carrying=True,
                                                                           clearance=clearance))

    def meta(self) -> dict:
        return {"grasp_provider": self.provider.name}


def furniture_of(task) -> Furniture:
    """The step's other objects (StepTask.others) and the room's walls as obstacles the body
    stays out of."""
    walls = () if task.room is None else wall_obstacles(task.room)
    return Furniture(tuple(Obstacle.of(g, t, yaw) for g, t, yaw in task.others) + walls)
