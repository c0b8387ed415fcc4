"""Each reward term of the paper against values computed by hand."""

from __future__ import annotations

import math

import torch

from hoigen.geometry.rotations import rot_z
from hoigen.physics import reward as rw


def test_rotation_error_is_the_angle_between():
    a = rot_z(torch.tensor([0.1, 0.0]))
    b = rot_z(torch.tensor([0.4, 0.0]))
    assert torch.allclose(rw.rotation_error(a, b), torch.tensor([0.3, 0.0]), atol=1e-6)


def test_body_reward_by_hand():
    # Two links with unnormalized weights (1, 3) -> normalized (0.25, 0.75).
    e_q = torch.tensor([[0.2, 0.1]])
    e_p = torch.tensor([[0.1, 0.0]])
    w = torch.tensor([1.0, 3.0])
    expected = 0.5 * math.exp(-15 * (0.25 * 0.04 + 0.75 * 0.01)) + 0.5 * math.exp(-15 * (0.25 * 0.01))
    assert math.isclose(float(rw.body_reward(e_q, e_p, w, w)), expected, rel_tol=1e-6)
    # A missing link (the target object before any interaction) leaves the other's weight at 1.
    present = torch.tensor([[True, False]])
    only_first = 0.5 * math.exp(-15 * 0.04) + 0.5 * math.exp(-15 * 0.01)
    assert math.isclose(float(rw.body_reward(e_q, e_p, w, w, present)), only_first, rel_tol=1e-6)
    assert float(rw.body_reward(torch.zeros(1, 2), torch.zeros(1, 2), w, w)) == 1.0


def test_hand_alpha_blend():
    d = torch.tensor([0.0, 0.25, 0.625, 1.0, 2.0])
    assert torch.allclose(rw.hand_alpha(d), torch.tensor([1.0, 1.0, 0.5, 0.0, 0.0]))


def test_hand_reward_by_hand():
    err_o = torch.tensor([[0.02, 0.04]])
    err_w = torch.tensor([[0.10, 0.00]])
    alpha = torch.tensor([[0.5, 1.0]])
    mixed = (0.5 * 0.02 + 0.5 * 0.10) + 0.04
    assert math.isclose(float(rw.hand_reward(err_o, err_w, alpha)), math.exp(-5 / 2 * mixed), rel_tol=1e-6)


def test_energy_and_total_by_hand():
    acc = torch.tensor([[[30.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 0.0]]])
    assert math.isclose(float(rw.energy_reward(acc)), math.exp(-(900 + 100) / 900), rel_tol=1e-6)
    total = rw.total_reward(torch.tensor([1.0]), torch.tensor([0.5]), torch.tensor([0.2]))
    assert math.isclose(float(total), 0.8 + 0.1 + 0.01, rel_tol=1e-6)
