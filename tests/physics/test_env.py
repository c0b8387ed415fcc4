"""The tracking environment: VecEnv shapes and dtypes, reference-state starts that reproduce the
reference, importance-sampled starts on pre-grasp frames, early termination."""

from __future__ import annotations

import numpy as np
import torch

from hoigen.physics.env import LINK_OBS, TrackingEnv
from hoigen.physics.reference import TRACKED_JOINTS, pregrasp_frames

from .conftest import FIRST_CONTACT, FRAMES

NUM_ENVS = 6


def test_reset_and_step_shapes(tracking_setup):
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, NUM_ENVS, threads=2)
    obs = env.get_observations()
    dim = LINK_OBS * (len(TRACKED_JOINTS) + 1)
    assert obs.batch_size == torch.Size([NUM_ENVS])
    assert obs["policy"].shape == (NUM_ENVS, dim) and obs["policy"].dtype == torch.float32
    assert env.num_actions == 153
    obs, rew, dones, extras = env.step(torch.zeros(NUM_ENVS, env.num_actions))
    assert obs["policy"].shape == (NUM_ENVS, dim)
    assert rew.shape == (NUM_ENVS,) and rew.dtype == torch.float32
    assert dones.shape == (NUM_ENVS,) and dones.dtype == torch.bool
    assert extras["time_outs"].shape == (NUM_ENVS,) and extras["time_outs"].dtype == torch.bool
    assert torch.isfinite(obs["policy"]).all() and ((rew > 0) & (rew <= 1.05)).all()


def test_reference_state_reproduces_the_reference(tracking_setup):
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 1, threads=1)
    env.reset(torch.zeros(1, dtype=torch.long), torch.tensor([5]))
    xpos = env.backend.datas[0].xpos[tracking_setup.humanoid.joint_body]
    assert np.abs(xpos - tracking_setup.reference.link_pos[5]).max() < 1e-5
    # tracked right at the reference, the body term is ~1 (the reward of the first PD step)
    env.step(torch.zeros(1, env.num_actions))
    assert float(env.last_terms["body"][0]) > 0.95


def test_importance_sampled_starts_land_on_pregrasp_frames(tracking_setup):
    frames = pregrasp_frames(tracking_setup.motion, "box")
    assert list(frames) == list(range(FIRST_CONTACT))
    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 8, threads=1, seed=3)
    object_batch = torch.nonzero(env._batch == 0).flatten()
    uniform = torch.nonzero(env._batch < 0).flatten()
    assert len(object_batch) == 6 and len(uniform) == 2  # one batch for the one object + the uniform share
    starts = torch.cat([env.sample_starts(object_batch) for _ in range(20)])
    assert set(starts.tolist()) <= set(range(FIRST_CONTACT))
    assert len(set(starts.tolist())) > 3  # random frames, not one
    assert (env.sample_starts(uniform) < FRAMES - 1).all()


def test_a_fall_or_a_drift_ends_the_episode(tracking_setup):
    from hoigen.conventions import BODY_TO_WORLD
    from hoigen.geometry.rotations import matrix_to_quaternion

    env = TrackingEnv(tracking_setup.humanoid, tracking_setup.reference, 3, threads=1)
    frames = torch.zeros(3, dtype=torch.long)
    env.reset(torch.arange(3), frames)
    qpos, qvel = env.reference_state(frames)
    # env 1 lies on the floor (body up along world -y, pelvis 0.15 m high): a fall
    lying = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) @ BODY_TO_WORLD
    qpos[1, 3:7] = torch.as_tensor(matrix_to_quaternion(lying), dtype=qpos.dtype)
    qpos[1, 2] = 0.15
    # env 2 stands 1 m east of the reference: a drift
    qpos[2, 0] += 1.0
    env.backend.set_state(torch.arange(3), qpos, qvel)
    env.prev_pos = env.backend.read()["xpos"][:, env.link_body]
    env._state = env.backend.read()
    _, _, dones, extras = env.step(torch.zeros(3, env.num_actions))
    assert env.last_terms["fell"].tolist() == [False, True, False]
    drift = env.last_terms["drift"].tolist()
    assert not drift[0] and drift[2]  # (lying down is also a drift)
    assert dones.tolist() == [False, True, True]
    assert extras["time_outs"].tolist() == [False, False, False]
    assert env.episode_length_buf.tolist() == [1, 0, 0]  # the failed ones were reset at once


def test_pd_targets_lead_the_reference_by_its_velocity(tracking_setup):
    """With a zero residual the PD target of a hinge is the next reference angle plus kv/kp times
    its velocity (kp (q* - q) + kv (dq* - dq) as a position actuator), plus the grip offset and
    the holding torque over kp."""
    from hoigen.physics.constants import (
        HOLD_FEEDFORWARD,
        PART_GAINS,
        VELOCITY_FEEDFORWARD,
    )

    ref = tracking_setup.reference
    env = TrackingEnv(tracking_setup.humanoid, ref, 2, threads=1)
    env.reset(torch.arange(2), torch.tensor([3, 7]))
    got = env.targets(torch.zeros(2, env.num_actions)).double().numpy()
    knee = tracking_setup.humanoid.model.actuator("left_knee_x").id
    leg = PART_GAINS["leg"]
    lead = VELOCITY_FEEDFORWARD * leg.damping_nms_rad / leg.stiffness_nm_rad
    for row, frame in enumerate((4, 8)):
        hold = HOLD_FEEDFORWARD * np.clip(ref.hold_torque[frame, knee], -leg.effort_nm, leg.effort_nm)
        want = (ref.hinges[frame, knee] + lead * ref.hinge_vel[frame, knee] + ref.grip[frame, knee]
                + hold / leg.stiffness_nm_rad)
        assert np.isclose(got[row, knee], want, atol=1e-6)
    residual = env.targets(torch.ones(2, env.num_actions)) - env.targets(torch.zeros(2, env.num_actions))
    from hoigen.physics.constants import ACTION_SCALE_RAD

    assert torch.allclose(residual, torch.full_like(residual, ACTION_SCALE_RAD))


def test_grip_curls_the_fingers_of_a_hand_in_contact_only():
    from types import SimpleNamespace

    from hoigen.conventions import LEFT_HAND_JOINTS, RIGHT_HAND_JOINTS
    from hoigen.physics.humanoid import ACTUATED_JOINTS, NUM_HINGES
    from hoigen.physics.reference import grip_offsets

    T, ramp, curl = 40, 4, 0.5
    contacts = np.zeros((T, 4))
    contacts[10:30, 0] = 1.0  # the left hand touches the object in frames 10-29; the right never
    hinges = np.random.default_rng(0).normal(0, 0.5, (T, NUM_HINGES))
    g = grip_offsets(SimpleNamespace(contacts=contacts), hinges, curl=curl, ramp_frames=ramp)
    left = [3 * i + a for i, j in enumerate(ACTUATED_JOINTS) if j in LEFT_HAND_JOINTS for a in range(3)]
    right = [3 * i + a for i, j in enumerate(ACTUATED_JOINTS) if j in RIGHT_HAND_JOINTS for a in range(3)]
    others = sorted(set(range(NUM_HINGES)) - set(left))
    assert np.allclose(g[20, left], curl * hinges[20, left])  # held: the grasp's curl, continued
    assert np.allclose(g[:, others], 0.0) and np.allclose(g[:, right], 0.0)
    assert np.allclose(g[:10], 0.0) and np.allclose(g[30:], 0.0)  # no squeeze out of contact
    w = g[10:30, left[0]] / (curl * hinges[10:30, left[0]])
    assert 0 < w[0] < 1 and 0 < w[-1] < 1 and np.allclose(w[ramp:-ramp], 1.0)  # ramped in and out
    assert np.allclose(grip_offsets(SimpleNamespace(contacts=contacts), hinges, curl=0.0), 0.0)


def test_holding_torques_mirror_on_a_symmetric_pose_and_stop_the_pd_sag(tracking_setup):
    """The standing rest pose is left-right symmetric, so its holding torques mirror (flexion
    equal, roll opposite); fed forward as kp offsets, they hold the pose ~10x closer than PD alone
    (which sags until its error pays for gravity)."""
    import mujoco

    from hoigen.conventions import JOINT_INDEX, NUM_BODY_JOINTS
    from hoigen.physics.humanoid import ACTUATED_JOINTS

    h, ref = tracking_setup.humanoid, tracking_setup.reference

    def hinges_of(name):
        i = 3 * ACTUATED_JOINTS.index(JOINT_INDEX[name])
        return ref.hold_torque[0, i:i + 3]

    for joint in ("knee", "hip", "shoulder"):
        left, right = hinges_of(f"left_{joint}"), hinges_of(f"right_{joint}")
        assert np.allclose(left * [1, -1, -1], right, atol=1e-3)  # x flexion equal; y, z mirrored
    assert hinges_of("left_knee")[0] < -1.0 and abs(hinges_of("left_shoulder")[2]) > 5.0  # real loads
    body = [3 * i + a for i, j in enumerate(ACTUATED_JOINTS) if j <= NUM_BODY_JOINTS for a in range(3)]
    errors = []
    for ctrl in (ref.hinges[0], None):
        env = TrackingEnv(h, ref, 1, terminate=False, threads=1)
        env.reset(torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long))
        d = env.backend.datas[0]
        d.ctrl[:] = env.ref_targets[0].double().numpy() if ctrl is None else ctrl
        mujoco.mj_step(h.model, d, nstep=120)
        errors.append(np.abs(d.qpos[h.hinge_qpos] - ref.hinges[0])[body].max())
    pd_only, held = errors
    assert pd_only > 0.02 and held < pd_only / 10
