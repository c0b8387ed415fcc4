"""The paper's four motion models as configurations of the one denoiser: which feature layout
each generates (hoigen.data.features), which entries are known (hard-masked), and which
per-frame / per-window conditions it sees. RefineNet adds the wrist-object relative loss.

Known entries (the masked motion condition S of the paper, in feature columns):
- coarse (CoarseNet, 214 columns): frame 0's human and object pose (all but the contact labels),
  the last frame's object pose, the pelvis xy at the waypoint frames 29, 59, 89, 119; object BPS
  and the action text as window conditions.
- refine (RefineNet, 236): CoarseNet's, plus the hand contact labels (the contact phases), each
  wrist's pose in the object frame while that hand is in contact (W), and the object pose while
  no hand holds it (the object-static condition S_r).
- finger (FingerNet, 90, one right hand; left hands mirrored): the first and last finger poses;
  per frame the 100 palm-point distances and the hand-local BPS.
- nav (navigation, 205): frame 0's pose and the pelvis xy and facing at the waypoint frames.
"""

from __future__ import annotations

import dataclasses

import torch

from hoigen.conventions import ANKLE, FOOT, WAYPOINT_EVERY_FRAMES, WINDOW_FRAMES, WRIST
from hoigen.data.features import LAYOUTS, feature_size
from hoigen.diffusion.denoiser import DenoiserConfig
from hoigen.diffusion.sampler import Conditions

MODEL_NAMES = ("coarse", "refine", "finger", "nav")
TEXT_DIM = 384  # MiniLM (the bundled text encoder); CLIP features are 512
FINGER_FRAMES = 31  # the corpus's finger clips (hoigen.data.cache.FINGER_WINDOW_FRAMES)
HAND_SCALE_M = 0.14  # FingerNet's hand-local BPS radius: its distances and deltas are divided by it
RELATIVE_LOSS_WEIGHT = 10.0  # wrist-object loss in metres x 10: a 1 cm error weighs like 0.1 std
CONTACT_ON = 0.5


def block(layout: str, name: str) -> slice:
    """The columns of block `name` in feature layout `layout`."""
    a = 0
    for n, k in LAYOUTS[layout]:
        if n == name:
            return slice(a, a + k)
        a += k
    raise KeyError(f"{layout} features have no block {name!r}")


def waypoint_frames(frames: int = WINDOW_FRAMES) -> list[int]:
    """Frames 29, 59, 89, 119 of a 120-frame window."""
    return list(range(WAYPOINT_EVERY_FRAMES - 1, frames, WAYPOINT_EVERY_FRAMES))


def _joint_xy(layout: str, joint: int = 0) -> slice:
    s = block(layout, "joint_positions")
    return slice(s.start + 3 * joint, s.start + 3 * joint + 2)


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """One of the four models: its name, the feature layout it generates and its conditions."""

    name: str
    features: str  # hoigen.data.features layout / feature-cache model
    frames: int
    text: bool
    geometry: bool  # object BPS (1024 x 3) + first object position (3)
    frame_cond_dim: int = 0
    title: str = ""

    @property
    def x_dim(self) -> int:
        return feature_size(self.features)

    @property
    def geometry_dim(self) -> int:
        return 1024 * 3 + 3 if self.geometry else 0

    def denoiser_config(self, **sizes) -> DenoiserConfig:
        sizes = {"known_interpolation": True, "residual_on_known": True, **sizes}
        return DenoiserConfig(x_dim=self.x_dim, frames=self.frames, frame_cond_dim=self.frame_cond_dim,
                              geometry_dim=self.geometry_dim, text_dim=TEXT_DIM if self.text else 0, **sizes)

    def known_mask(self, raw: torch.Tensor) -> torch.Tensor:
        """(B, L, D) 1 where an entry is a condition, from the window `raw` (B, L, D) in feature
        units (only RefineNet reads it: its contact labels place W and the static object)."""
        _B, L, _D = raw.shape
        m = torch.zeros_like(raw)
        last = L - 1
        if self.name in ("coarse", "refine"):
            lay = self.features
            contacts = block(lay, "contacts")
            m[:, 0, :contacts.start] = 1.0
            m[:, 0, contacts.stop:] = 1.0
            m[:, last, block(lay, "object_position")] = 1.0
            m[:, last, block(lay, "object_rotation")] = 1.0
            wp = waypoint_frames(L)
            m[:, wp, _joint_xy(lay)] = 1.0
            if self.name == "refine":
                m[:, wp, block(lay, "root_xy")] = 1.0
                hands = slice(contacts.start, contacts.start + 2)  # left hand, right hand
                m[:, :, hands] = 1.0
                held = raw[:, :, hands] > CONTACT_ON  # (B, L, 2)
                w = block(lay, "wrists_in_object_frame")
                for k in range(2):
                    cols = slice(w.start + 9 * k, w.start + 9 * k + 9)
                    m[:, :, cols] = torch.maximum(m[:, :, cols], held[:, :, k:k + 1].to(m.dtype))
                free = (~held.any(-1)).to(m.dtype)[..., None]  # (B, L, 1)
                for name in ("object_position", "object_rotation"):
                    cols = block(lay, name)
                    m[:, :, cols] = torch.maximum(m[:, :, cols], free)
        elif self.name == "finger":
            m[:, 0] = 1.0
            m[:, last] = 1.0
        elif self.name == "nav":
            lay = self.features
            feet = block(lay, "foot_contacts")
            m[:, 0, :feet.start] = 1.0
            wp = waypoint_frames(L)
            root = block(lay, "root_position")
            m[:, wp, root.start:root.start + 2] = 1.0
            m[:, wp, block(lay, "heading_cos_sin")] = 1.0
            m[:, wp, _joint_xy(lay)] = 1.0
        return m

    def frame_condition(self, batch: dict) -> torch.Tensor | None:
        """(B, L, F) per-frame conditions (FingerNet's palm distances and hand BPS), or None."""
        if not self.frame_cond_dim:
            return None
        d = batch["hand_distances"].float() / HAND_SCALE_M
        b = batch["hand_bps"].float().flatten(2) / HAND_SCALE_M
        return torch.cat([d, b], -1)

    def geometry_condition(self, batch: dict) -> torch.Tensor | None:
        """(B, 3075) the object BPS deltas and its first position (canonical frame), or None."""
        if not self.geometry:
            return None
        return torch.cat([batch["bps"].float().flatten(1), batch["object_position0"].float()], -1)

    def conditions(self, batch: dict, stats) -> Conditions:
        """The Conditions of a batch of training windows: known values are the window's own."""
        x = batch["x"]
        raw = stats.denormalize(x)
        return Conditions(known=x, known_mask=self.known_mask(raw), frame_cond=self.frame_condition(batch),
                          geometry=self.geometry_condition(batch),
                          text=batch["text"].float() if self.text and batch["text"].shape[-1] else None)


SPECS: dict[str, ModelSpec] = {
    "coarse": ModelSpec("coarse", "interaction", WINDOW_FRAMES, text=True, geometry=True,
                        title="CoarseNet: full body without fingers, object motion, contacts"),
    "refine": ModelSpec("refine", "refine", WINDOW_FRAMES, text=True, geometry=True,
                        title="RefineNet: body and object aligned to the wrist-object poses"),
    "finger": ModelSpec("finger", "finger", FINGER_FRAMES, text=False, geometry=False,
                        frame_cond_dim=100 + 256 * 3, title="FingerNet: 15 finger joints of one hand"),
    "nav": ModelSpec("nav", "navigation", WINDOW_FRAMES, text=False, geometry=False,
                     title="Navigation: walking full body along waypoints"),
}


def spec(name: str) -> ModelSpec:
    from hoigen.errors import HoigenError

    if name not in SPECS:
        raise HoigenError(f"unknown motion model {name!r}; choose one of {', '.join(MODEL_NAMES)}.")
    return SPECS[name]


# --- RefineNet's wrist-object relative loss ---------------------------------------------------


def wrist_object_points(raw: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(B, L, 2, P, 3): the object points `points` (B, P, 3) (object frame) in each wrist's frame
    (left, right), from refine features `raw` (B, L, 236) in feature units:
    K_w = R_w^-1 (R_o K + T_o - T_w)."""
    from hoigen.geometry.rotations import rotation_6d_to_matrix

    lay = "refine"
    B, L, _ = raw.shape
    To = raw[..., block(lay, "object_position")]
    Ro = raw[..., block(lay, "object_rotation")].reshape(B, L, 3, 3)
    world = torch.einsum("blij,bpj->blpi", Ro, points) + To[:, :, None]
    pos, rot = block(lay, "joint_positions"), block(lay, "joint_rotations_6d")
    out = []
    for side in ("left", "right"):
        j = WRIST[side]
        Tw = raw[..., pos.start + 3 * j:pos.start + 3 * j + 3]
        Rw = rotation_6d_to_matrix(raw[..., rot.start + 6 * j:rot.start + 6 * j + 6])
        out.append(torch.einsum("blji,blpj->blpi", Rw, world - Tw[:, :, None]))
    return torch.stack(out, 2)


def relative_loss(pred_raw: torch.Tensor, true_raw: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """The wrist-object relative loss: mean L1 (metres) between predicted and true object points
    in each wrist's frame, over the frames where that hand is in contact (true labels)."""
    contacts = block("refine", "contacts")
    held = (true_raw[..., contacts.start:contacts.start + 2] > CONTACT_ON).float()  # (B, L, 2)
    err = (wrist_object_points(pred_raw, points) - wrist_object_points(true_raw, points)).abs().mean((-1, -2))
    return (err * held).sum() / held.sum().clamp_min(1.0)


# --- planted feet ------------------------------------------------------------------------------

FOOT_CONTACT_BLOCKS = {"interaction": ("contacts", 2), "refine": ("contacts", 2), "navigation": ("foot_contacts", 0)}


def foot_slide_loss(layout: str, pred_raw: torch.Tensor, true_raw: torch.Tensor) -> torch.Tensor:
    """Mean horizontal step (metres per frame) of the predicted ankle and toe-ball joints over the
    frame pairs where the true label has that foot planted on both frames (MDM's foot-contact
    loss, with our labels); 0 when no foot is planted. `layout`: a feature layout with feet labels;
    pred_raw, true_raw (B, L, D) in feature units."""
    name, first = FOOT_CONTACT_BLOCKS[layout]
    c = block(layout, name)
    planted = true_raw[..., c.start + first:c.start + first + 2] > CONTACT_ON  # (B, L, 2) left, right
    both = (planted[:, 1:] & planted[:, :-1]).to(pred_raw.dtype)  # (B, L-1, 2)
    pos = block(layout, "joint_positions")
    steps = []
    for k, side in enumerate(("left", "right")):
        for j in (ANKLE[side], FOOT[side]):
            xy = pred_raw[..., pos.start + 3 * j:pos.start + 3 * j + 2]
            steps.append((xy.diff(dim=1).norm(dim=-1) * both[..., k]))
    weight = 2.0 * both.sum()
    return torch.stack(steps).sum() / weight.clamp_min(1.0)


def extra_loss(model_spec: ModelSpec, x0_pred: torch.Tensor, batch: dict, stats,
               foot_weight: float = 0.0) -> torch.Tensor | None:
    """The model's loss beyond the L1 on x0 (RefineNet's relative loss, weighted; `foot_weight` x
    the foot-slide loss for the models with feet), or None."""
    feet = bool(foot_weight) and model_spec.features in FOOT_CONTACT_BLOCKS
    if model_spec.name != "refine" and not feet:
        return None
    pred, true = stats.denormalize(x0_pred), stats.denormalize(batch["x"])
    terms = []
    if model_spec.name == "refine":
        terms.append(RELATIVE_LOSS_WEIGHT * relative_loss(pred, true, batch["object_points"].float()))
    if feet:
        terms.append(foot_weight * foot_slide_loss(model_spec.features, pred, true))
    return sum(terms)
