"""Grasp providers: the interaction asks one for a grasp of an object, selected by name the way
planner backends are (`make_grasp_provider("rule")`).

A provider answers `GraspRequest -> Grasp` for one body; it raises `NoGraspError` when the object
cannot be held from that side (the caller then tries another side, or reports it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from hoigen.registry import Registry

if TYPE_CHECKING:
    import trimesh

    from hoigen.body.skeleton import BodyModel
    from hoigen.grasp.types import Grasp


@dataclass
class GraspRequest:
    """What an interaction knows when it needs a grasp.

    mesh: the object, object frame (bottom-centre origin, front +y); size (3,) its bbox, metres;
    category: catalog id (or the user's kind); toward_local_xy (2,): direction, object frame,
    from the object to where the person comes from; object_z_m: the object's bottom height in
    the world at the pick-up; support_z_m: the height of the object's own top, if it has one.
    style / side / height_frac / finger_pitch_deg: wishes (None = the provider's choice): a
    one- or two-handed grasp, the hand of a one-handed grasp, the grasp height as a fraction of
    the object's height, the finger pitch. wrist_start: per side, a wrist pose (R (3, 3), t (3,))
    in the object frame to start from (an optimizer starts from a predicted wrist pose).
    sdf: the object's signed distance (scene.mesh), if the caller has one built.
    """

    mesh: trimesh.Trimesh
    size: np.ndarray
    category: str
    toward_local_xy: np.ndarray
    object_z_m: float = 0.0
    support_z_m: float | None = None
    style: str | None = None
    side: str | None = None
    height_frac: float | None = None
    finger_pitch_deg: float | None = None
    wrist_start: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    sdf: object | None = None


@runtime_checkable
class GraspProvider(Protocol):
    """Answers grasp requests for one body."""

    name: str

    def grasp(self, body: BodyModel, request: GraspRequest) -> Grasp:
        """A grasp of the requested object; NoGraspError when there is none from that side."""
        ...


# name -> factory() -> GraspProvider
GRASP_REGISTRY: Registry[GraspProvider] = Registry(
    "grasp provider", {"rule": "hoigen.procedural.interaction:RuleGraspProvider",
                       "optimized": "hoigen.grasp.optimizer:OptimizedGraspProvider"})
GRASP_PROVIDERS = GRASP_REGISTRY.factories
register_grasp_provider = GRASP_REGISTRY.register
grasp_provider_names = GRASP_REGISTRY.names


def make_grasp_provider(name: str = "rule") -> GraspProvider:
    """The provider registered as `name`; HoigenError naming the known ones otherwise."""
    return GRASP_REGISTRY.make(name)
