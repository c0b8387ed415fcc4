"""The body a run uses: real SMPL-X when the user has the model files (HOIGEN_SMPLX_DIR), else
the default body. Both have the same surface (`BodyModel`: offsets, capsules, `.fk`).

SMPL-X's joints are its rest joints (J_regressor on the shaped template) carried by the same
kinematic chain as `forward_kinematics`, so the SMPL-X body is a `BodyModel` whose offsets come
from the model; the smplx package adds the skinned mesh (`SmplxBody.vertices`).
"""

from __future__ import annotations

import copy
import os
from pathlib import Path

import numpy as np
import torch

from hoigen.body.skeleton import BodyModel, build_body, default_body, dress_skeleton
from hoigen.conventions import JOINT_INDEX, NUM_JOINTS, PARENTS, hand_slice
from hoigen.errors import HoigenError

SMPLX_DIR_ENV = "HOIGEN_SMPLX_DIR"
SMPLX_NUM_BETAS = 10
SMPLX_GENDER = "neutral"
_MODEL_STEM = "SMPLX_NEUTRAL"
_MODEL_EXTS = ("npz", "pkl")


class SmplxBody(BodyModel):
    """A BodyModel built from an SMPL-X model (gender neutral, 10 betas, full hand pose,
    flat hand mean); `.vertices(...)` skins its mesh, `.faces` (F, 3)."""

    smplx_model: torch.nn.Module
    betas: torch.Tensor  # (10,)
    pelvis_rest: torch.Tensor  # (3,) SMPL-X rest pelvis; hoigen's rest frame puts it at 0

    def vertices(self, trans, root_orient, pose_body, pose_hand=None) -> torch.Tensor:
        """Mesh vertices (..., V, 3) in the world for the same parameters as `.fk`."""
        trans = torch.as_tensor(trans, dtype=self.dtype, device=self.device)
        batch = trans.shape[:-1]
        n = int(np.prod(batch)) if batch else 1

        def flat(x, d):
            if x is None:
                return torch.zeros(n, d, dtype=self.dtype, device=self.device)
            return (
                torch.as_tensor(x, dtype=self.dtype, device=self.device)
                .expand(*batch, d)
                .reshape(n, d)
            )

        hand = flat(pose_hand, 90)
        zeros3 = torch.zeros(n, 3, dtype=self.dtype, device=self.device)
        out = self.smplx_model(
            betas=self.betas.expand(n, -1),
            global_orient=flat(root_orient, 3),
            body_pose=flat(pose_body, 63),
            left_hand_pose=hand[:, hand_slice("left")],
            right_hand_pose=hand[:, hand_slice("right")],
            jaw_pose=zeros3,
            leye_pose=zeros3,
            reye_pose=zeros3,
            expression=torch.zeros(
                n, self.smplx_model.num_expression_coeffs, dtype=self.dtype, device=self.device
            ),
            # SMPL-X rotates about its rest pelvis and then adds transl.
            transl=trans.reshape(n, 3) - self.pelvis_rest,
        )
        v = out.vertices
        return v.reshape(*batch, v.shape[-2], 3)

    @property
    def faces(self) -> np.ndarray:
        return np.asarray(self.smplx_model.faces, dtype=np.int64)

    def to(self, device=None, dtype=None) -> SmplxBody:
        out = super().to(device, dtype)
        out.smplx_model = copy.deepcopy(self.smplx_model).to(device=device, dtype=dtype)
        out.betas = self.betas.to(device=device, dtype=dtype)
        out.pelvis_rest = self.pelvis_rest.to(device=device, dtype=dtype)
        return out


def smplx_model_file(folder: str | os.PathLike) -> Path:
    """The SMPL-X neutral model file in `folder` or `folder/smplx`; HoigenError if missing."""
    folder = Path(folder).expanduser()
    for d in (folder, folder / "smplx"):
        for ext in _MODEL_EXTS:
            if (d / f"{_MODEL_STEM}.{ext}").is_file():
                return d / f"{_MODEL_STEM}.{ext}"
    raise HoigenError(
        f"{SMPLX_DIR_ENV}={folder} holds no {_MODEL_STEM}.npz (nor in {folder / 'smplx'}); "
        f"point {SMPLX_DIR_ENV} at the folder with the SMPL-X model files or unset it."
    )


def load_body(device: torch.device | str | None = None, betas=None) -> BodyModel:
    """SMPL-X when HOIGEN_SMPLX_DIR is set (needs `pip install 'hoigen[smplx]'`), else the
    default body. `betas` (10,) shape coefficients for SMPL-X (zeros by default)."""
    folder = os.environ.get(SMPLX_DIR_ENV)
    if not folder:
        return default_body(device=device)
    try:
        import smplx  # noqa: PLC0415 - optional dependency
    except ImportError as err:
        raise HoigenError(
            f"{SMPLX_DIR_ENV} is set but the smplx package is not installed; run "
            f"pip install 'hoigen[smplx]' (or unset {SMPLX_DIR_ENV} to use the default body)."
        ) from err
    path = smplx_model_file(folder)
    model = smplx.SMPLX(
        model_path=str(path.parent),
        gender=SMPLX_GENDER,
        num_betas=SMPLX_NUM_BETAS,
        use_pca=False,
        flat_hand_mean=True,
        ext=path.suffix[1:],
    )
    return smplx_body_from_model(model, betas).to(device)


def smplx_body_from_model(model, betas=None) -> SmplxBody:
    """A SmplxBody from a loaded `smplx.SMPLX` model and shape `betas` (10,)."""
    parents = [int(p) for p in model.parents.tolist()][:NUM_JOINTS]
    parents[0] = -1
    if tuple(parents) != PARENTS:
        raise ValueError("the SMPL-X model's kinematic tree differs from conventions.PARENTS")
    with torch.no_grad():
        b = (
            torch.zeros(SMPLX_NUM_BETAS)
            if betas is None
            else torch.as_tensor(betas, dtype=torch.float32)
        )
        v_template = model.v_template.float()
        shapedirs = model.shapedirs[..., :SMPLX_NUM_BETAS].float()
        v = v_template + torch.einsum("vcb,b->vc", shapedirs, b)
        J = (model.J_regressor.float() @ v)[:NUM_JOINTS].double().numpy()
        v = v.double().numpy()
    offsets = np.zeros_like(J)
    offsets[1:] = J[1:] - J[np.asarray(PARENTS[1:])]
    floor_y, top_y = float(v[:, 1].min()), float(v[:, 1].max())
    height = top_y - floor_y
    ankle_h = 0.5 * (J[JOINT_INDEX["left_ankle"], 1] + J[JOINT_INDEX["right_ankle"], 1]) - floor_y
    head_top = top_y - J[JOINT_INDEX["head"], 1]
    extras, radii = dress_skeleton(offsets, height, float(ankle_h), float(head_top))
    base = build_body(offsets, extras, radii, height, name="smplx")
    body = SmplxBody.__new__(SmplxBody)
    body.__dict__.update(base.__dict__)
    body.smplx_model = model
    body.betas = b
    body.pelvis_rest = torch.as_tensor(J[0], dtype=torch.float32)
    return body
