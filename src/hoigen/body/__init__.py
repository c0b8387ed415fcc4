"""The body: default skeleton with SMPL-X joints and fingers, FK, hand points, IK, SMPL-X."""

from hoigen.body.skeleton import (
    BodyModel,
    BodyParams,
    Capsules,
    default_body,
    forward_kinematics,
    params_to_local_rotmats,
    standing_root_orient,
    standing_trans,
)

__all__ = [
    "BodyModel",
    "BodyParams",
    "Capsules",
    "default_body",
    "forward_kinematics",
    "params_to_local_rotmats",
    "standing_root_orient",
    "standing_trans",
]
