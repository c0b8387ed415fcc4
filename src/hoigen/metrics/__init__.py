"""Metrics of the paper's tables and hoigen's own quality bounds, as pure functions on arrays.

`motion`: foot sliding and height, human speed limits, MPJPE, waypoint error (T_xy).
`contact`: hand-object penetration and gap, contact labels and scores, objects moving without
contact or not resting on their support, goal pose errors, and `motion_quality`, the one summary
of a whole Motion that the corpus statistics and the tests share.
`layout`: a written plan's layout against what its instruction is expected to do (PE_p, PE_o,
missed relations), from the scene and plan.json alone.
`hand`: contact coverage (CC) and intersection volume (IV) on exact point-mesh distances and mesh
booleans; `interaction`: T_obj, O_obj, waypoint T_xy, unheld-object frames, floor / support depth;
`windows`: per-frame tracks of a sequence and the table figures of one window; `baseline`: the
procedural generator re-run on a held-out task; `tables`: `hoigen eval interaction / navigation`.
"""

from hoigen.metrics.contact import (
    MAX_FOOT_SLIDE_M_PER_CONTACT_FRAME,
    MIN_FOOT_HEIGHT_M,
    MotionQuality,
    contact_labels_from_kinematics,
    contact_precision_recall_f1,
    goal_pose_error,
    hand_object_distances,
    motion_quality,
    object_moves_only_in_contact,
    object_resting_error,
)
from hoigen.metrics.layout import (
    Expectation,
    ExpectedRelation,
    LayoutScore,
    score_layout,
)
from hoigen.metrics.motion import (
    ANGULAR_SPEED_LIMIT_RAD_S,
    FINGER_ANGULAR_SPEED_LIMIT_RAD_S,
    HUMAN_JOINT_SPEED_LIMITS_MPS,
    JOINT_SPEED_LIMIT_GROUPS_MPS,
    Violation,
    angular_speed_violations,
    angular_speeds,
    estimate_floor_height,
    foot_skating_chois,
    foot_slide_per_contact_frame,
    h_feet,
    joint_speed_violations,
    joint_speeds,
    min_foot_height,
    mpjpe,
    root_xy_error_at_waypoints,
    waypoint_frames,
)

__all__ = [
    "ANGULAR_SPEED_LIMIT_RAD_S", "FINGER_ANGULAR_SPEED_LIMIT_RAD_S", "HUMAN_JOINT_SPEED_LIMITS_MPS",
    "JOINT_SPEED_LIMIT_GROUPS_MPS", "MAX_FOOT_SLIDE_M_PER_CONTACT_FRAME", "MIN_FOOT_HEIGHT_M", "MotionQuality",
    "Violation", "angular_speed_violations", "angular_speeds", "contact_labels_from_kinematics",
    "contact_precision_recall_f1", "Expectation", "ExpectedRelation", "LayoutScore", "score_layout",
    "estimate_floor_height", "foot_skating_chois", "foot_slide_per_contact_frame",
    "goal_pose_error", "h_feet", "hand_object_distances", "joint_speed_violations", "joint_speeds",
    "min_foot_height", "motion_quality", "mpjpe", "object_moves_only_in_contact", "object_resting_error",
    "root_xy_error_at_waypoints", "waypoint_frames",
]
