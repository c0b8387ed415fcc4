"""The denoiser, the four models' condition masks, the wrist-object loss and the inpainting
samplers (DDPM 1000 and DDIM n steps)."""

import numpy as np
import pytest
import torch

from hoigen.diffusion.denoiser import Denoiser, DenoiserConfig
from hoigen.diffusion.models import (
    SPECS,
    block,
    foot_slide_loss,
    relative_loss,
    waypoint_frames,
    wrist_object_points,
)
from hoigen.diffusion.sampler import Conditions, sample, target_guidance
from hoigen.errors import HoigenError
from hoigen.geometry.rotations import matrix_to_rotation_6d, random_rotations

TINY = {"d_model": 32, "layers": 1, "heads": 2, "geometry_hidden": 16}


def _inputs(s, B, seed=0):
    g = torch.Generator().manual_seed(seed)
    raw = torch.rand(B, s.frames, s.x_dim, generator=g)
    return {"x_t": torch.randn(B, s.frames, s.x_dim, generator=g), "t": torch.randint(0, 1000, (B,), generator=g),
                "known": raw, "known_mask": s.known_mask(raw),
                "frame_cond": torch.randn(B, s.frames, s.frame_cond_dim, generator=g) if s.frame_cond_dim else None,
                "geometry": torch.randn(B, s.geometry_dim, generator=g) if s.geometry else None,
                "text": torch.randn(B, 384, generator=g) if s.text else None}


@pytest.mark.parametrize("name", list(SPECS))
def test_denoiser_maps_each_models_inputs_to_a_window_of_its_features(name):
    s = SPECS[name]
    net = Denoiser(s.denoiser_config(**TINY))
    out = net(**_inputs(s, 3))
    assert out.shape == (3, s.frames, s.x_dim) and torch.isfinite(out).all()
    assert s.x_dim == {"coarse": 214, "refine": 236, "finger": 90, "nav": 205}[name]


def test_condition_masks_are_the_papers_known_entries():
    wp = waypoint_frames()
    assert wp == [29, 59, 89, 119]
    c = SPECS["coarse"].known_mask(torch.zeros(1, 120, 214))[0]
    assert c[0, :210].all() and not c[0, 210:].any()  # first human + object pose, not its contacts
    assert c[119, :12].all() and c[119, 14:210].sum() == 0  # last object pose; pelvis xy as waypoint
    assert c[wp][:, 12:14].all() and c[1:119].sum() == 2 * 3  # only pelvis xy at 29, 59, 89 between
    n = SPECS["nav"].known_mask(torch.zeros(1, 120, 205))[0]
    assert n[0, :203].all() and not n[0, 203:].any()
    assert n[wp][:, [0, 1, 3, 4, 5, 6]].all() and n[1:119].sum() == 3 * 6
    f = SPECS["finger"].known_mask(torch.zeros(1, 31, 90))[0]
    assert f[0].all() and f[30].all() and not f[1:30].any()


def test_refine_mask_holds_wrists_while_in_contact_and_the_object_while_free():
    raw = torch.zeros(1, 120, 236)
    raw[0, 40:80, 210] = 1.0  # left hand holds frames 40-79
    m = SPECS["refine"].known_mask(raw)[0]
    w = block("refine", "wrists_in_object_frame")
    left, right = slice(w.start, w.start + 9), slice(w.start + 9, w.stop)
    assert m[40:80, left].all() and not m[1:40, left].any() and not m[80:119, left].any()
    assert not m[1:119, right].any()
    assert m[1:40, :12].all() and m[80:, :12].all() and not m[40:80, :12].any()  # object static while free
    assert m[:, 210:212].all() and not m[1:, 212:214].any()  # hand contact phases given, feet not


def test_wrist_object_points_are_the_object_points_in_the_wrist_frame():
    rng = np.random.default_rng(0)
    Ro, Rw = random_rotations(2, seed=3)
    To, Tw = rng.normal(size=3), rng.normal(size=3)
    raw = np.zeros((1, 2, 236))
    raw[..., :3], raw[..., 3:12] = To, Ro.reshape(9)
    pos, rot = block("refine", "joint_positions"), block("refine", "joint_rotations_6d")
    for j in (20, 21):
        raw[..., pos.start + 3 * j:pos.start + 3 * j + 3] = Tw
        raw[..., rot.start + 6 * j:rot.start + 6 * j + 6] = matrix_to_rotation_6d(Rw)
    K = rng.normal(size=(1, 5, 3))
    got = wrist_object_points(torch.tensor(raw), torch.tensor(K)).numpy()
    want = (K[0] @ Ro.T + To - Tw) @ Rw
    np.testing.assert_allclose(got[0, 0, 0], want, atol=1e-9)
    np.testing.assert_allclose(got[0, 1, 1], want, atol=1e-9)
    raw_t = torch.tensor(raw)
    assert float(relative_loss(raw_t, raw_t, torch.tensor(K))) == 0.0


@pytest.mark.parametrize("layout", ["interaction", "refine", "navigation"])
def test_foot_slide_loss_is_the_planted_feet_step_and_ignores_swinging_ones(layout):
    """The left foot's ankle and toe joints slide 1 cm per frame over frames 0-5 where its true
    label says planted (and 5 cm per frame after, where it swings): the loss is 0.01 m. The
    right foot is planted and still. Nothing planted: 0."""
    from hoigen.conventions import ANKLE, FOOT
    from hoigen.data.features import feature_size

    L = 10
    true = torch.zeros(1, L, feature_size(layout), dtype=torch.float64)
    name, first = ("foot_contacts", 0) if layout == "navigation" else ("contacts", 2)
    c = block(layout, name)
    true[0, :6, c.start + first] = 1.0  # left planted on frames 0..5
    true[0, :, c.start + first + 1] = 1.0  # right planted throughout
    pred = true.clone()
    pos = block(layout, "joint_positions")
    x = torch.cat([0.01 * torch.arange(6.0, dtype=torch.float64), 0.05 + 0.05 * torch.arange(4.0, dtype=torch.float64)])
    for j in (ANKLE["left"], FOOT["left"]):
        pred[0, :, pos.start + 3 * j] = x
        pred[0, :, pos.start + 3 * j + 1] = 3.0  # a constant y
    # 5 left pairs x 2 joints at 0.01, 9 right pairs x 2 joints at 0: mean over 28 steps
    want = (5 * 2 * 0.01) / (2 * (5 + 9))
    assert float(foot_slide_loss(layout, pred, true)) == pytest.approx(want, abs=1e-12)
    assert float(foot_slide_loss(layout, true, true)) == 0.0
    free = torch.zeros_like(true)
    assert float(foot_slide_loss(layout, pred, free)) == 0.0


def _tiny_net():
    torch.manual_seed(0)
    return Denoiser(DenoiserConfig(x_dim=6, frames=16, d_model=16, layers=1, heads=2))


def _cond(seed=0):
    g = torch.Generator().manual_seed(seed)
    known = torch.randn(2, 16, 6, generator=g)
    mask = torch.zeros(2, 16, 6)
    mask[:, 0] = 1.0
    mask[:, 15, :3] = 1.0
    mask[:, [4, 9], 1] = 1.0
    return Conditions(known=known, known_mask=mask)


@pytest.mark.parametrize("scheduler,steps", [("ddim", 10), ("ddim", 50), ("ddpm", 1000)])
def test_samplers_return_the_known_entries_exactly_and_repeat_with_the_seed(scheduler, steps):
    net, cond = _tiny_net(), _cond()
    a = sample(net, cond, scheduler, steps, seed=5)
    m = cond.known_mask > 0
    assert a.shape == cond.known.shape and torch.isfinite(a).all()
    assert torch.equal(a[m], cond.known[m])
    assert torch.equal(a, sample(net, cond, scheduler, steps, seed=5))
    if scheduler == "ddim":  # (a third 1000-step DDPM run would add seconds for nothing new)
        assert not torch.allclose(a[~m], sample(net, cond, scheduler, steps, seed=6)[~m])


def test_without_inpainting_the_known_entries_are_only_conditions():
    net, cond = _tiny_net(), _cond()
    a = sample(net, cond, "ddim", 10, seed=0, inpaint=False)
    m = cond.known_mask > 0
    assert not torch.equal(a[m], cond.known[m])


def test_guidance_pulls_unmasked_entries_towards_a_target():
    net, cond = _tiny_net(), _cond()
    cond.known_mask[:] = 0.0  # nothing hard-masked: only the guidance term acts
    target = torch.full((2, 1, 1), 3.0)
    free = sample(net, cond, "ddim", 10, seed=0)
    pulled = sample(net, cond, "ddim", 10, seed=0, guidance=target_guidance([8], [2], target), guidance_scale=0.4)
    assert (pulled[:, 8, 2] - 3.0).abs().max() < (free[:, 8, 2] - 3.0).abs().min()


def test_step_counts_are_checked():
    with pytest.raises(HoigenError, match="divides 1000"):
        sample(_tiny_net(), _cond(), "ddim", 30)
    with pytest.raises(HoigenError, match="1000 steps"):
        sample(_tiny_net(), _cond(), "ddpm", 50)


def test_known_entries_are_interpolated_over_time_for_the_network():
    from hoigen.diffusion.denoiser import interpolate_known

    known, mask = torch.zeros(1, 10, 3), torch.zeros(1, 10, 3)
    known[0, 2, 0], known[0, 6, 0] = 1.0, 5.0
    mask[0, [2, 6], 0] = 1.0
    known[0, 4, 1], mask[0, 4, 1] = 7.0, 1.0
    known[0, :, 2] = 9.0  # never known: not given
    out = interpolate_known(known, mask)[0]
    assert out[:, 0].tolist() == [1, 1, 1, 2, 3, 4, 5, 5, 5, 5]
    assert out[:, 1].tolist() == [7.0] * 10 and out[:, 2].tolist() == [0.0] * 10


def test_a_residual_denoiser_starts_from_the_interpolated_conditions():
    from hoigen.diffusion.denoiser import interpolate_known

    net = Denoiser(DenoiserConfig(x_dim=6, frames=16, d_model=16, layers=1, heads=2, known_interpolation=True,
                                  residual_on_known=True))
    torch.nn.init.zeros_(net.out[1].weight)
    torch.nn.init.zeros_(net.out[1].bias)
    cond = _cond()
    x0 = net(torch.randn(2, 16, 6), torch.tensor([999, 10]), cond.known, cond.known_mask)
    assert torch.equal(x0, interpolate_known(cond.known, cond.known_mask))
