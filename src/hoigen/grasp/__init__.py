"""Grasps of large objects: what a grasp is (`Grasp`, `HandGrasp`, object frame), what an
interaction asks for (`GraspRequest`), and the providers that answer (`make_grasp_provider`).

Two providers: the procedural rule-based choice ("rule", the procedural generator's default)
and the DexGraspNet-style optimizer of the paper (§5.2.2, "optimized": `grasp.optimizer`, on
the hand of `grasp.hand` and the energy of `grasp.energy`), which starts from the rule's wrists.
"""

from hoigen.grasp.provider import (
    GRASP_PROVIDERS,
    GraspProvider,
    GraspRequest,
    grasp_provider_names,
    make_grasp_provider,
    register_grasp_provider,
)
from hoigen.grasp.types import Grasp, HandGrasp

__all__ = [
    "GRASP_PROVIDERS", "Grasp", "GraspProvider", "GraspRequest", "HandGrasp", "grasp_provider_names",
    "make_grasp_provider", "register_grasp_provider",
]
