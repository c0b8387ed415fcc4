"""The quality bounds that procedural and synthesized motion must meet, defined once: the corpus
statistics, `hoigen eval motion` and MotionQuality.problems() all read them from here.

Each bound is (comparison, limit) on a figure of data.stats.quality_figures (metres, degrees,
counts); a figure meets it when `figure <comparison> limit` holds (NaN never does).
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


def meets_bound(name: str, value: float) -> bool:
    """Whether `value` of the figure `name` meets its bound."""
    op, bound = QUALITY_BOUNDS[name]
    return {"<": value < bound, "<=": value <= bound, ">": value > bound}[op]
