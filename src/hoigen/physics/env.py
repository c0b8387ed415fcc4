"""The batched tracking environment (rsl_rl's VecEnv): N humanoids follow one reference; the
observation is link and object states in the heading frame plus the next frame's targets, the
reward the paper's, episodes end on a fall or a large drift, and starts are importance-sampled
pre-grasp frames (one batch of environments per object)."""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from hoigen.conventions import JOINT_INDEX, LEFT_HAND_JOINTS, NUM_BODY_JOINTS, WRIST
from hoigen.geometry.rotations import heading_yaw_from_root, matrix_to_quaternion, rot_z
from hoigen.physics import reward as rw
from hoigen.physics.backends import make_backend
from hoigen.physics.constants import (
    ACTION_SCALE_RAD,
    BODY_REWARD_WEIGHTS,
    CONTROL_DT_S,
    CONTROL_HZ,
    DRIFT_LIMIT_M,
    ENERGY_LINKS,
    FALL_HEIGHT_M,
    HOLD_FEEDFORWARD,
    MAX_EPISODE_S,
    SUBSTEPS,
    VELOCITY_FEEDFORWARD,
)
from hoigen.physics.humanoid import Humanoid
from hoigen.physics.reference import FINGER_JOINTS, TRACKED_JOINTS, TrackingReference

ACTION_CLIP = 3.0  # policy outputs are clipped to +-this before scaling
# Besides one batch per object, this share of the environments starts at uniformly drawn frames,
# so that the walk before the first pre-grasp frame is learned too (our addition to the paper).
UNIFORM_START_SHARE = 0.25
LINK_OBS = 13 + 7  # state (position, wxyz, linear and angular velocity) + target (position, wxyz)


def _heading(rot_root: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) rotation about z of each body's heading (root rotations (N, 3, 3))."""
    return rot_z(heading_yaw_from_root(rot_root))


class TrackingEnv(VecEnv):
    """`num_envs` copies of `humanoid` tracking `reference` on `device` ('cpu' or 'cuda').

    terminate: end episodes on falls / drift; auto_reset: restart ended episodes at once (both
    False for evaluation rollouts); seed: start frames.
    Observations: TensorDict {"policy": (N, obs_dim)}; actions (N, H) in units of
    ACTION_SCALE_RAD around the reference joint angles; rewards (N,); dones (N,) bool.
    """

    def __init__(self, humanoid: Humanoid, reference: TrackingReference, num_envs: int, device: str = "cpu",
                 seed: int = 0, threads: int | None = None, terminate: bool = True, auto_reset: bool = True):
        self.humanoid = humanoid
        self.reference = reference
        self.num_envs = int(num_envs)
        self.num_actions = humanoid.num_actions
        self.device = torch.device(device)
        self.max_episode_length = int(MAX_EPISODE_S * CONTROL_HZ)
        self.terminate = terminate
        self.auto_reset = auto_reset
        self.cfg = {"num_envs": self.num_envs, "frames": reference.num_frames}
        self.backend = make_backend(device, humanoid.model, self.num_envs, threads)
        self.generator = torch.Generator().manual_seed(int(seed))
        dev = self.device

        def t(x, dtype=torch.float32):
            return torch.as_tensor(np.asarray(x), dtype=dtype, device=dev)

        ref = reference
        tracked = list(TRACKED_JOINTS)
        self.T = ref.num_frames
        self.ref_hinges = t(ref.hinges)
        self.ref_hinge_vel = t(ref.hinge_vel)
        m = humanoid.model
        lead = VELOCITY_FEEDFORWARD * -m.actuator_biasprm[:, 2] / m.actuator_gainprm[:, 0]  # kv / kp per hinge
        effort = m.actuator_forcerange[:, 1]
        hold = HOLD_FEEDFORWARD * np.clip(ref.hold_torque, -effort, effort) / m.actuator_gainprm[:, 0]
        self.ref_targets = t(ref.hinges + lead[None] * ref.hinge_vel + ref.grip + hold)  # the PD-only targets
        self.ref_pos = t(ref.link_pos[:, tracked])
        self.ref_rot = t(ref.link_rot[:, tracked])
        self.ref_vel = t(ref.link_vel[:, tracked])
        self.ref_angvel = t(ref.link_angvel[:, tracked])
        self.ref_root_pos = t(ref.root_pos)
        self.ref_root_quat = t(ref.root_quat)
        K = len(humanoid.objects)
        self.K = K
        self.ref_obj_pos = t(ref.obj_pos).reshape(K, self.T, 3)
        self.ref_obj_rot = t(ref.obj_rot).reshape(K, self.T, 3, 3)
        self.ref_obj_vel = t(ref.obj_vel).reshape(K, self.T, 3)
        self.ref_obj_angvel = t(ref.obj_angvel).reshape(K, self.T, 3)
        self.ref_target = t(ref.target, torch.long)
        self.ref_alpha = t(ref.alpha)

        h = humanoid
        self.link_body = t(h.joint_body[tracked], torch.long)
        self.obj_body = t([o.body_id for o in h.objects], torch.long)
        self.hinge_qpos = t(h.hinge_qpos, torch.long)
        self.hinge_dof = t(h.hinge_dof, torch.long)
        self.obj_qpos = [o.qpos_adr for o in h.objects]
        self.obj_qvel = [o.qvel_adr for o in h.objects]
        pos_of = {j: i for i, j in enumerate(tracked)}
        names = [n for n in BODY_REWARD_WEIGHTS if n != "object"]
        self.reward_links = t([pos_of[JOINT_INDEX[n]] for n in names], torch.long)
        w = np.array([BODY_REWARD_WEIGHTS[n] for n in [*names, "object"]])
        self.w_q, self.w_p = t(w[:, 0]), t(w[:, 1])
        self.finger_links = t([pos_of[j] for j in FINGER_JOINTS], torch.long)
        side = np.array([0 if j in LEFT_HAND_JOINTS else 1 for j in FINGER_JOINTS])
        self.finger_side = t(side, torch.long)
        self.finger_wrist = t([pos_of[WRIST["left"] if s == 0 else WRIST["right"]] for s in side], torch.long)
        self.energy_links = t([pos_of[JOINT_INDEX[n]] for n in ENERGY_LINKS], torch.long)
        self.body_links = t([pos_of[j] for j in range(NUM_BODY_JOINTS + 1)], torch.long)

        n = self.num_envs
        self.frame = torch.zeros(n, dtype=torch.long, device=dev)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.prev_pos = torch.zeros(n, len(tracked), 3, device=dev)
        self.prev_vel = torch.zeros(n, len(tracked), 3, device=dev)
        self.prev_obj_pos = torch.zeros(n, K, 3, device=dev)
        self._batch = self._start_batches()
        self.last_terms: dict[str, torch.Tensor] = {}
        self.reset(torch.arange(n, device=dev))

    # --- starts -----------------------------------------------------------------------------
    def _start_batches(self) -> torch.Tensor:
        """(N,) the start batch of each environment: k < K draws pre-grasp frames of object k,
        -1 draws uniformly (UNIFORM_START_SHARE of them, or all when there is no pre-grasp)."""
        n = self.num_envs
        usable = [k for k, f in enumerate(self.reference.pregrasp) if len(f)]
        batch = torch.full((n,), -1, dtype=torch.long)
        n_uniform = n if not usable else round(UNIFORM_START_SHARE * n)
        for i in range(n_uniform, n):
            batch[i] = usable[(i - n_uniform) % len(usable)]
        return batch.to(self.device)

    def sample_starts(self, env_ids: torch.Tensor) -> torch.Tensor:
        """Start frames (len(env_ids),) for the environments: importance-sampled by batch."""
        out = torch.empty(len(env_ids), dtype=torch.long)
        last = max(self.T - 2, 0)
        for k, i in enumerate(env_ids.tolist()):
            b = int(self._batch[i])
            if b < 0:
                out[k] = int(torch.randint(0, last + 1, (1,), generator=self.generator))
            else:
                frames = self.reference.pregrasp[b]
                out[k] = int(frames[int(torch.randint(0, len(frames), (1,), generator=self.generator))])
        return out.clamp(max=last).to(self.device)

    def reference_state(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """qpos (n, nq) and qvel (n, nv) of the reference at `frames` (n,)."""
        m = self.humanoid.model
        n = len(frames)
        qpos = torch.zeros(n, m.nq, device=self.device)
        qvel = torch.zeros(n, m.nv, device=self.device)
        qpos[:, 0:3] = self.ref_root_pos[frames]
        qpos[:, 3:7] = self.ref_root_quat[frames]
        qpos[:, self.hinge_qpos] = self.ref_hinges[frames]
        R0 = self.ref_rot[frames, 0]
        qvel[:, 0:3] = self.ref_vel[frames, 0]
        qvel[:, 3:6] = (R0.transpose(-1, -2) @ self.ref_angvel[frames, 0][..., None])[..., 0]  # body frame
        qvel[:, self.hinge_dof] = self.ref_hinge_vel[frames]
        for k, (qa, va) in enumerate(zip(self.obj_qpos, self.obj_qvel)):
            R = self.ref_obj_rot[k, frames]
            qpos[:, qa:qa + 3] = self.ref_obj_pos[k, frames]
            qpos[:, qa + 3:qa + 7] = matrix_to_quaternion(R)
            qvel[:, va:va + 3] = self.ref_obj_vel[k, frames]
            qvel[:, va + 3:va + 6] = (R.transpose(-1, -2) @ self.ref_obj_angvel[k, frames][..., None])[..., 0]
        return qpos, qvel

    @torch.inference_mode()  # the env's tensors are updated in place inside and outside training
    def reset(self, env_ids: torch.Tensor, frames: torch.Tensor | None = None) -> None:
        """Put `env_ids` at reference frames (importance-sampled unless `frames` is given)."""
        if len(env_ids) == 0:
            return
        frames = self.sample_starts(env_ids) if frames is None else frames.to(self.device)
        qpos, qvel = self.reference_state(frames)
        self.backend.set_state(env_ids, qpos, qvel)
        self.frame[env_ids] = frames
        self.episode_length_buf[env_ids] = 0
        st = self.backend.read()
        pos = st["xpos"][env_ids][:, self.link_body]
        self.prev_vel[env_ids] = self.ref_vel[frames]
        self.prev_pos[env_ids] = pos - self.ref_vel[frames] * CONTROL_DT_S
        if self.K:
            self.prev_obj_pos[env_ids] = st["xpos"][env_ids][:, self.obj_body] - self.ref_obj_vel[:, frames].transpose(0, 1) * CONTROL_DT_S
        self._state = st

    # --- observations -----------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self._observe(self._state)}, batch_size=[self.num_envs], device=self.device)

    def _observe(self, st: dict[str, torch.Tensor]) -> torch.Tensor:
        pos = st["xpos"][:, self.link_body]
        rot = st["xmat"][:, self.link_body]
        vel = (pos - self.prev_pos) / CONTROL_DT_S
        angvel = st["cvel"][:, self.link_body, :3]
        root = pos[:, :1]
        HT = _heading(rot[:, 0]).transpose(-1, -2)[:, None]  # (N, 1, 3, 3) world -> heading
        nxt = (self.frame + 1).clamp(max=self.T - 1)

        def loc(v):  # vectors (N, L, 3) in the heading frame
            return (HT @ v[..., None])[..., 0]

        parts = [loc(pos - root), matrix_to_quaternion(HT @ rot), loc(vel), loc(angvel),
                 loc(self.ref_pos[nxt] - root), matrix_to_quaternion(HT @ self.ref_rot[nxt])]
        if self.K:
            opos = st["xpos"][:, self.obj_body]
            orot = st["xmat"][:, self.obj_body]
            ovel = (opos - self.prev_obj_pos) / CONTROL_DT_S
            oang = st["cvel"][:, self.obj_body, :3]
            rpos = self.ref_obj_pos[:, nxt].transpose(0, 1)
            rrot = self.ref_obj_rot[:, nxt].transpose(0, 1)
            parts += [loc(opos - root), matrix_to_quaternion(HT @ orot), loc(ovel), loc(oang), loc(rpos - root),
                      matrix_to_quaternion(HT @ rrot)]
        n = self.num_envs
        return torch.cat([p.reshape(n, -1) for p in parts], -1)

    @property
    def obs_dim(self) -> int:
        return LINK_OBS * (len(TRACKED_JOINTS) + self.K)

    # --- step -------------------------------------------------------------------------------
    def targets(self, actions: torch.Tensor) -> torch.Tensor:
        """PD targets (N, H) for actions (N, H): the next frame's PD-only targets (reference angles
        led by their velocity, fingers squeezing a held object) plus the policy's residual."""
        nxt = (self.frame + 1).clamp(max=self.T - 1)
        return self.ref_targets[nxt] + ACTION_SCALE_RAD * actions.to(self.device).clamp(-ACTION_CLIP, ACTION_CLIP)

    @torch.inference_mode()
    def step(self, actions: torch.Tensor):
        ctrl = self.targets(actions)
        self.backend.step(ctrl, SUBSTEPS)
        st = self.backend.read()
        self.frame = (self.frame + 1).clamp(max=self.T - 1)
        self.episode_length_buf += 1
        pos = st["xpos"][:, self.link_body]
        vel = (pos - self.prev_pos) / CONTROL_DT_S
        acc = (vel - self.prev_vel) / CONTROL_DT_S
        rewards, terms = self._reward(st, pos, acc)
        err = (pos[:, self.body_links] - self.ref_pos[self.frame][:, self.body_links]).norm(dim=-1).mean(-1)
        fell = pos[:, 0, 2] < self.ref_pos[self.frame, 0, 2] - FALL_HEIGHT_M
        drift = err > DRIFT_LIMIT_M
        unstable = st["unstable"]
        failed = (fell | drift | unstable) if self.terminate else unstable
        time_out = (self.episode_length_buf >= self.max_episode_length) | (self.frame >= self.T - 1)
        dones = failed | time_out
        self.last_terms = {**terms, "fell": fell, "drift": drift, "unstable": unstable, "body_error_m": err}
        extras = {"time_outs": time_out & ~failed,
                  "log": {f"/reward/{k}": v.mean() for k, v in terms.items()}}
        self.prev_vel = vel
        self.prev_pos = pos
        if self.K:
            self.prev_obj_pos = st["xpos"][:, self.obj_body]
        self._state = st
        done_ids = torch.nonzero(dones).flatten()
        if len(done_ids) and self.auto_reset:
            self.reset(done_ids)
        return self.get_observations(), rewards, dones, extras

    def _reward(self, st, pos, acc) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        f = self.frame
        n = self.num_envs
        rot = st["xmat"][:, self.link_body]
        ref_pos, ref_rot = self.ref_pos[f], self.ref_rot[f]
        links = self.reward_links
        e_q = rw.rotation_error(rot[:, links], ref_rot[:, links])
        e_p = (pos[:, links] - ref_pos[:, links]).norm(dim=-1)
        target = self.ref_target[f]
        present = torch.ones(n, len(links) + 1, dtype=torch.bool, device=self.device)
        fingers = pos[:, self.finger_links]
        ref_fingers = ref_pos[:, self.finger_links]
        if self.K:
            k = target.clamp(min=0)
            opos = st["xpos"][:, self.obj_body][torch.arange(n), k]
            orot = st["xmat"][:, self.obj_body][torch.arange(n), k]
            rpos, rrot = self.ref_obj_pos[k, f], self.ref_obj_rot[k, f]
            e_q = torch.cat([e_q, rw.rotation_error(orot, rrot)[:, None]], -1)
            e_p = torch.cat([e_p, (opos - rpos).norm(dim=-1)[:, None]], -1)
            present[:, -1] = target >= 0
            sim_o = (orot.transpose(-1, -2)[:, None] @ (fingers - opos[:, None])[..., None])[..., 0]
            ref_o = (rrot.transpose(-1, -2)[:, None] @ (ref_fingers - rpos[:, None])[..., None])[..., 0]
            err_o = (sim_o - ref_o).norm(dim=-1)
        else:
            e_q = torch.cat([e_q, torch.zeros(n, 1, device=self.device)], -1)
            e_p = torch.cat([e_p, torch.zeros(n, 1, device=self.device)], -1)
            present[:, -1] = False
            err_o = torch.zeros(n, len(self.finger_links), device=self.device)
        wrist_pos, wrist_rot = pos[:, self.finger_wrist], rot[:, self.finger_wrist]
        rwp, rwr = ref_pos[:, self.finger_wrist], ref_rot[:, self.finger_wrist]
        sim_w = (wrist_rot.transpose(-1, -2) @ (fingers - wrist_pos)[..., None])[..., 0]
        ref_w = (rwr.transpose(-1, -2) @ (ref_fingers - rwp)[..., None])[..., 0]
        err_w = (sim_w - ref_w).norm(dim=-1)
        alpha = self.ref_alpha[f][:, self.finger_side] * (target >= 0)[:, None]
        r_body = rw.body_reward(e_q, e_p, self.w_q, self.w_p, present)
        r_hand = rw.hand_reward(err_o, err_w, alpha)
        r_energy = rw.energy_reward(acc[:, self.energy_links])
        total = rw.total_reward(r_body, r_hand, r_energy)
        return total, {"body": r_body, "hand": r_hand, "energy": r_energy}
