"""Rotations, rigid transforms and interpolation on numpy arrays or torch tensors (same kind out).

Quaternions are (w, x, y, z); 6D is the first two columns, concat(R[..., :, 0], R[..., :, 1]).
"""

from hoigen.geometry.interpolation import (
    interpolate_positions,
    interpolate_rotations,
    lerp,
    minimum_jerk,
    slerp,
    slerp_matrices,
    smoothstep,
)
from hoigen.geometry.rotations import (
    axis_angle_to_matrix,
    axis_angle_to_quaternion,
    heading_yaw_from_root,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    matrix_to_rotation_6d,
    quaternion_conjugate,
    quaternion_multiply,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
    random_rotations,
    rot_z,
    rotation_6d_to_matrix,
    yaw_from_matrix,
)
from hoigen.geometry.transforms import compose, invert_transform, make_transform, transform_points

__all__ = [
    "axis_angle_to_matrix",
    "axis_angle_to_quaternion",
    "compose",
    "heading_yaw_from_root",
    "interpolate_positions",
    "interpolate_rotations",
    "invert_transform",
    "lerp",
    "make_transform",
    "matrix_to_axis_angle",
    "matrix_to_quaternion",
    "matrix_to_rotation_6d",
    "minimum_jerk",
    "quaternion_conjugate",
    "quaternion_multiply",
    "quaternion_to_axis_angle",
    "quaternion_to_matrix",
    "random_rotations",
    "rot_z",
    "rotation_6d_to_matrix",
    "slerp",
    "slerp_matrices",
    "smoothstep",
    "transform_points",
    "yaw_from_matrix",
]
