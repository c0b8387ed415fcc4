"""Carry waypoints that would make the walk double back."""

from __future__ import annotations

import numpy as np

from hoigen.procedural.sequence import without_cusps


def test_a_carry_waypoint_that_doubles_back_is_left_out():
    # Pulled back beside the start, the waypoint would send the person off and back again.
    assert without_cusps(np.zeros(2), np.array([[-1.0, 1.0]]), np.array([2.0, 0.2])) is None
    # A gentle bend is kept, and of two waypoints only the one that makes the loop goes.
    kept = without_cusps(np.zeros(2), np.array([[1.0, 0.5], [0.2, 1.5], [2.0, 1.0]]), np.array([3.0, 1.0]))
    np.testing.assert_array_equal(kept, [[1.0, 0.5], [2.0, 1.0]])
    assert without_cusps(np.zeros(2), None, np.ones(2)) is None
