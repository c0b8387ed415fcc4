"""The quality bounds that procedural and synthesized motion must meet, defined once: the corpus
statistics, `hoigen eval motion` and MotionQuality.problems() all read them from here.

Each bound is (comparison, limit) on a figure of data.stats.quality_figures (QUALITY_BOUNDS) or
of metrics.naturalness.Naturalness (NATURALNESS_BOUNDS; metres, degrees, counts, m/s^2); a figure
meets it when `figure <comparison> limit` holds (NaN never does).
"""

from __future__ import annotations

QUALITY_BOUNDS: dict[str, tuple[str, float]] = {
    "foot_slide_m_per_contact_frame": ("<", 0.005),  # planted feet slide < 0.5 cm per contact frame
    "min_foot_height_m": (">", -0.005),  # no foot point more than 5 mm below the floor
    "contact_penetration_max_m": ("<=", 0.005),
    "contact_gap_max_m": ("<=", 0.01),
    "resting_error_max_m": ("<=", 0.005),
    "goal_position_error_max_m": ("<=", 0.05),
    "goal_yaw_error_max_deg": ("<=", 10.0),
    "unheld_object_frames": ("<=", 0),
    "joint_speed_violations": ("<=", 0),
    "angular_speed_violations": ("<=", 0),
}

# How a person moves (issue 9): today's procedural motion breaks these; they are the yardstick.
NATURALNESS_BOUNDS: dict[str, tuple[str, float]] = {
    "body_furniture_depth_max_m": ("<=", 0.02),  # no body part more than 2 cm into furniture
    "carried_object_furniture_depth_max_m": ("<=", 0.02),  # nor a carried object
    "body_floor_depth_max_m": ("<=", 0.02),  # nor through the floor (a knee kneeling, a hand on it)
    "body_wall_depth_max_m": ("<=", 0.02),  # nor through the walls
    "object_wall_depth_max_m": ("<=", 0.02),  # nor a moved object
    "turn_excess_max_deg": ("<=", 90.0),  # no turn more than 90 deg beyond the shortest way round
    "turn_in_place_frame_fraction": ("<", 0.10),  # under 10 % of frames turning on the spot
    "pelvis_vertical_accel_p95_walking_mps2": ("<", 6.0),  # captured walking ~3-5 m/s^2
    "fingertip_gap_holding_m": ("<=", 0.01),  # the closest fingertips within 1 cm while holding
}


def bound_of(name: str) -> tuple[str, float]:
    """The (comparison, limit) of figure `name` in QUALITY_BOUNDS or NATURALNESS_BOUNDS."""
    return QUALITY_BOUNDS[name] if name in QUALITY_BOUNDS else NATURALNESS_BOUNDS[name]


def meets_bound(name: str, value: float) -> bool:
    """Whether `value` of the figure `name` (of either table) meets its bound."""
    op, bound = bound_of(name)
    return {"<": value < bound, "<=": value <= bound, ">": value > bound}[op]
