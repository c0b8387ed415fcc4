"""Physics backends behind one surface: many MuJoCo simulations of one model stepped together.
`cpu`: MjData per environment stepped in a thread pool (mj_step releases the GIL); `cuda`:
mujoco-warp, all worlds in one batched GPU data. Selected by name through a Registry."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

import mujoco
import numpy as np
import torch

from hoigen.errors import HoigenError
from hoigen.registry import Registry

# mujoco-warp's contact and constraint pools (per world; contacts are a shared pool of this
# many per world).
WARP_CONTACTS_PER_WORLD = 128
WARP_CONSTRAINTS_PER_WORLD = 512


class Backend(Protocol):
    """N simulations of `model`. State and readings are torch tensors on `device` (float32):
    qpos (N, nq), qvel (N, nv), xpos (N, nbody, 3), xmat (N, nbody, 3, 3), cvel (N, nbody, 6)
    (angular, then linear, world axes), unstable (N,) bool: the last step diverged (NaN / huge
    accelerations) and the simulation was reset."""

    num_envs: int
    device: torch.device

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None: ...

    def step(self, ctrl: torch.Tensor, substeps: int) -> None: ...

    def read(self) -> dict[str, torch.Tensor]: ...


class CpuBackend:
    """One MjData per environment; `threads` workers each step a slice of them."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, device: str = "cpu", threads: int | None = None):
        self.model = model
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.datas = [mujoco.MjData(model) for _ in range(self.num_envs)]
        for d in self.datas:
            mujoco.mj_forward(model, d)
        self.threads = max(1, min(self.num_envs, threads or os.cpu_count() or 1))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._slices = np.array_split(np.arange(self.num_envs), self.threads)
        self.unstable = np.zeros(self.num_envs, dtype=bool)

    def set_state(self, env_ids, qpos, qvel) -> None:
        qpos = qpos.detach().cpu().double().numpy()
        qvel = qvel.detach().cpu().double().numpy()
        for k, i in enumerate(env_ids.tolist()):
            d = self.datas[i]
            mujoco.mj_resetData(self.model, d)
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            mujoco.mj_forward(self.model, d)

    def step(self, ctrl, substeps: int) -> None:
        ctrl = ctrl.detach().cpu().double().numpy()
        m = self.model
        bad = int(mujoco.mjtWarning.mjWARN_BADQACC)

        def run(idx: np.ndarray) -> None:
            for i in idx:
                d = self.datas[i]
                d.ctrl[:] = ctrl[i]
                before = d.warning[bad].number
                mujoco.mj_step(m, d, nstep=substeps)
                self.unstable[i] = d.warning[bad].number != before  # MuJoCo reset this simulation

        if self._pool is None:
            run(self._slices[0])
        else:
            list(self._pool.map(run, self._slices))

    def read(self) -> dict[str, torch.Tensor]:
        ds = self.datas

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(x).to(self.device, torch.float32)

        return {
            "qpos": t(np.stack([d.qpos for d in ds])),
            "qvel": t(np.stack([d.qvel for d in ds])),
            "xpos": t(np.stack([d.xpos for d in ds])),
            "xmat": t(np.stack([d.xmat for d in ds]).reshape(self.num_envs, -1, 3, 3)),
            "cvel": t(np.stack([d.cvel for d in ds])),
            "unstable": torch.from_numpy(self.unstable.copy()).to(self.device),
        }

    def contacts(self, env: int) -> list[tuple[int, int]]:
        """(geom1, geom2) of the active contacts of environment `env` (the rollouts that write
        tracked.npz run on this backend, whatever trained the policy)."""
        d = self.datas[env]
        return [(int(c.geom1), int(c.geom2)) for c in d.contact[: d.ncon]]


class WarpBackend:
    """All environments as worlds of one mujoco-warp data on the GPU (`pip install mujoco-warp`)."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, device: str = "cuda", threads: int | None = None):
        try:
            import mujoco_warp as mjw
            import warp as wp
        except ImportError as err:
            raise HoigenError(f"--device cuda needs mujoco-warp ({err}); install it with "
                              "`pip install mujoco-warp` or use --device cpu.") from None
        self._mjw, self._wp = mjw, wp
        self.model = model
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.m = mjw.put_model(model)
        self.d = mjw.make_data(model, nworld=self.num_envs, nconmax=WARP_CONTACTS_PER_WORLD * self.num_envs,
                               njmax=WARP_CONSTRAINTS_PER_WORLD)
        self._view = {k: wp.to_torch(getattr(self.d, k)) for k in ("qpos", "qvel", "ctrl", "xpos", "xmat", "cvel")}

    def set_state(self, env_ids, qpos, qvel) -> None:
        ids = env_ids.to(self.device)
        self._view["qpos"][ids] = qpos.to(self.device, self._view["qpos"].dtype)
        self._view["qvel"][ids] = qvel.to(self.device, self._view["qvel"].dtype)
        self._mjw.forward(self.m, self.d)

    def step(self, ctrl, substeps: int) -> None:
        self._view["ctrl"][:] = ctrl.to(self.device, self._view["ctrl"].dtype)
        for _ in range(substeps):
            self._mjw.step(self.m, self.d)

    def read(self) -> dict[str, torch.Tensor]:
        v = self._view
        n = self.num_envs
        qacc = self._wp.to_torch(self.d.qacc)
        return {"qpos": v["qpos"].float(), "qvel": v["qvel"].float(), "xpos": v["xpos"].float(),
                "xmat": v["xmat"].float().reshape(n, -1, 3, 3), "cvel": v["cvel"].float(),
                "unstable": ~torch.isfinite(qacc).all(-1)}


BACKENDS: Registry[Backend] = Registry("physics backend", {
    "cpu": "hoigen.physics.backends:CpuBackend",
    "cuda": "hoigen.physics.backends:WarpBackend",
})


def make_backend(device: str, model: mujoco.MjModel, num_envs: int, threads: int | None = None) -> Backend:
    """The backend for `--device` ('cpu' or 'cuda[:N]')."""
    kind = "cuda" if str(device).startswith("cuda") else str(device)
    return BACKENDS.make(kind, model, num_envs, device=device, threads=threads)
