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
