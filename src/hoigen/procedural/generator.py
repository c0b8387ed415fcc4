"""The procedural generator behind the synthesis interface (hoigen.synthesis.Generator): for each
plan step, the grasp choice (which side to stand at, through a grasp provider), the walk there,
and the interaction blocks (reach, lift, carry, put down, release, step away).
"""

from __future__ import annotations

import numpy as np

from hoigen.clip import Clip
from hoigen.grasp.provider import make_grasp_provider
from hoigen.procedural.posture import standing_state
from hoigen.procedural.sequence import (
    Approach,
    Interaction,
    ObjectInfo,
    choose_approach,
    interact,
    navigate,
)


class ProceduralGenerator:
    """Rule-based motion on the default (or SMPL-X) body; `seed` varies walking style and speeds.

    grasp_provider: the name of the grasp provider (hoigen.grasp) that plans each grasp."""

    name = "procedural"

    def __init__(self, scene, body, seed: int = 0, grasp_provider: str = "rule"):
        self.scene = scene
        self.body = body
        self.rng = np.random.default_rng(seed)
        self.provider = make_grasp_provider(grasp_provider)

    def start(self) -> Clip:
        """The person standing at the scene's human start."""
        human = self.scene.human
        return standing_state(self.body, np.asarray(human.position, float), human.yaw_rad)

    def approach(self, state: Clip, task) -> Approach:
        """Which side of the object to stand at, with which grasp: the side facing the end of the
        planned approach path (else where the person is), if both standing points are free."""
        path = task.approach_path
        from_xy = path[-1] if path is not None and len(path) else state.trans[-1, :2]
        return choose_approach(self.body, ObjectInfo.from_geometry(task.geometry), task.start_t, task.start_yaw,
                               task.goal_t, task.goal_yaw, from_xy, start_keep_out=task.keep_out,
                               goal_keep_out=task.keep_out, room=task.room, provider=self.provider)

    def navigate(self, state: Clip, task, approach: Approach) -> Clip:
        return navigate(self.body, state, approach, task.approach_path, rng=self.rng, keep_out=task.keep_out,
                        room=task.room)

    def interact(self, state: Clip, task, approach: Approach) -> Interaction:
        return interact(self.body, state, ObjectInfo.from_geometry(task.geometry), approach, task.start_t,
                        task.start_yaw, task.goal_t, task.goal_yaw, carry_path=task.carry_path, rng=self.rng,
                        goal_keep_out=task.keep_out)

    def meta(self) -> dict:
        return {"grasp_provider": self.provider.name}
