"""The navigation walk's timing (navigation.walk.timed_path): the heading conditions it gives the
model never turn faster than TURN_RATE_RAD_S, the corpus' own turning speed, so a walk that sets
off facing away from its path turns on the spot first and a walk ending facing back turns longer."""

import math

import numpy as np
import pytest

from hoigen.conventions import FPS, WINDOW_FRAMES, yaw_of_vector
from hoigen.navigation.walk import SETTLE_FRAMES, TURN_RATE_RAD_S, timed_path


def _rate(yaw: np.ndarray) -> float:
    return float(np.abs(np.diff(yaw)).max() * FPS)


def test_a_walk_setting_off_backwards_turns_on_the_spot_at_the_corpus_rate_first():
    path = np.array([[0.0, 0.0], [4.0, 0.0]])  # east
    east = float(yaw_of_vector(np.array([1.0, 0.0])))
    start = east + math.radians(150.0)  # facing 150 deg away from it
    xy, yaw, K = timed_path(path, end_yaw=east, start_yaw=start)
    assert len(xy) == K * (WINDOW_FRAMES - 1) + 1
    assert yaw[0] == pytest.approx(start) and (yaw[-1] - east) % (2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert _rate(yaw) <= TURN_RATE_RAD_S * 1.001
    # it stands while it turns: still at the start until the turn is most of the way done
    still = np.flatnonzero(np.linalg.norm(xy - path[0], axis=1) > 1e-9)[0]
    turned = abs(yaw[still] - yaw[0])
    assert turned > math.radians(100.0)
    np.testing.assert_allclose(xy[-1], path[-1], atol=1e-9)


def test_a_walk_facing_its_path_sets_off_at_once_and_turns_at_the_end_as_fast_as_allowed():
    path = np.array([[0.0, 0.0], [0.0, 3.0]])  # north, yaw 0
    xy, yaw, _ = timed_path(path, end_yaw=math.pi, start_yaw=0.0)  # ends facing back south
    assert np.linalg.norm(xy[1] - xy[0]) > 0.0  # no turn first
    assert _rate(yaw) <= TURN_RATE_RAD_S * 1.001
    arrive = np.flatnonzero(np.linalg.norm(xy - path[-1], axis=1) < 1e-9)[0]
    # the half turn at the end takes longer than the settle frames (which suit a small one)
    assert len(yaw) - 1 - arrive > SETTLE_FRAMES
    assert abs(abs(yaw[-1] - yaw[arrive]) - math.pi) < 1e-9


def test_turning_on_the_spot_with_no_path_takes_its_time_too():
    xy, yaw, _ = timed_path(np.array([[1.0, 2.0]]), end_yaw=2.0, start_yaw=-2.0)
    np.testing.assert_allclose(xy, np.broadcast_to([1.0, 2.0], xy.shape), atol=1e-12)
    assert _rate(yaw) <= TURN_RATE_RAD_S * 1.001
    assert abs(yaw[-1] - yaw[0]) == pytest.approx(2 * math.pi - 4.0, abs=1e-9)  # the short way round
