"""The MuJoCo humanoid: it compiles, matches the body model joint for joint, weighs what its
capsules weigh at human density, and stands under PD."""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from hoigen.conventions import FACE_JOINTS, JOINT_NAMES, NUM_JOINTS
from hoigen.physics.constants import (
    HUMAN_DENSITY_KG_M3,
    PART_GAINS,
    SIM_TIMESTEP_S,
    SUBSTEPS,
    part_of,
)
from hoigen.physics.humanoid import (
    ACTUATED_JOINTS,
    NUM_HINGES,
    angles_to_local_rotmats,
    build_humanoid,
    hinge_angles,
)

STAND_SECONDS = 2.0
STAND_PELVIS_DROP_M = 0.05  # the pelvis may settle this much onto its soles, no more
FK_TOLERANCE_M = 1e-5


def test_counts_match_the_body_model(body):
    h = build_humanoid(body)
    m = h.model
    assert m.nbody == 1 + NUM_JOINTS  # the world plus a body per SMPL-X joint, phalanges included
    assert sorted(m.body(i).name for i in range(1, m.nbody)) == sorted(JOINT_NAMES)
    assert [m.body(int(b)).name for b in h.joint_body] == list(JOINT_NAMES)
    parents = [m.body_parentid[int(b)] for b in h.joint_body[1:]]
    from hoigen.conventions import PARENTS

    assert parents == [int(h.joint_body[p]) for p in PARENTS[1:]]  # the same kinematic tree
    assert len(ACTUATED_JOINTS) == NUM_JOINTS - 1 - len(FACE_JOINTS)  # 51: all but pelvis and face
    assert m.njnt == 1 + NUM_HINGES and m.nu == NUM_HINGES == 153
    assert m.ngeom == 1 + len(body.capsules)  # floor + one capsule per capsule of the body
    assert np.isclose(m.opt.timestep, SIM_TIMESTEP_S) and SUBSTEPS == 4


def test_gains_limits_and_mass(body):
    h = build_humanoid(body)
    m = h.model
    act = m.actuator("left_knee_x").id
    leg = PART_GAINS["leg"]
    assert m.actuator_gainprm[act, 0] == leg.stiffness_nm_rad
    assert m.actuator_biasprm[act, 2] == -leg.damping_nms_rad
    assert np.allclose(m.actuator_forcerange[act], [-leg.effort_nm, leg.effort_nm])
    finger = m.joint("right_index2_z").id
    assert np.allclose(m.jnt_range[finger], np.deg2rad(PART_GAINS["finger"].range_deg) * np.array([-1, 1]))
    assert part_of("right_index2") == "finger"
    r = body.capsules.radius.double().numpy()
    length = (body.capsules.end - body.capsules.start).norm(dim=-1).double().numpy()
    volume = np.pi * r**2 * length + 4.0 / 3.0 * np.pi * r**3
    assert np.isclose(h.body_mass_kg, HUMAN_DENSITY_KG_M3 * volume.sum(), rtol=1e-6)


def test_soles_collide_as_foot_wide_boxes_on_the_capsules_floor_line(body):
    """Soles and toes are boxes FOOT_HALF_WIDTH_M to each side (a capsule foot rests on a line and
    rolls over sideways), with the capsule's underside and length, so the body stands as high."""
    from hoigen.physics.constants import FOOT_HALF_WIDTH_M

    h = build_humanoid(body)
    m = h.model
    names = list(body.capsules.names)
    for name in ("left_sole", "right_sole", "left_toes", "right_toes"):
        g = m.geom(name).id
        c = names.index(name)
        a, e = body.capsules.start[c].double().numpy(), body.capsules.end[c].double().numpy()
        r = float(body.capsules.radius[c])
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        assert np.isclose(m.geom_size[g, 0], FOOT_HALF_WIDTH_M)
        assert np.isclose(m.geom_pos[g, 1] - m.geom_size[g, 1], min(a[1], e[1]) - r)  # the same underside
        assert np.isclose(2 * m.geom_size[g, 2], abs(e[2] - a[2]) + 2 * r)  # the capsule's length
    assert m.geom_type[m.geom("left_shank").id] == mujoco.mjtGeom.mjGEOM_CAPSULE


def test_hinge_angles_reproduce_forward_kinematics(body):
    rng = np.random.default_rng(0)
    pose_body = rng.normal(0, 0.4, 63)
    pose_hand = rng.normal(0, 0.3, 90)
    root = np.array([0.3, -1.2, 0.5])
    trans = np.array([0.2, 0.1, 0.95])
    joints, global_R = body.fk(trans, root, pose_body, pose_hand)
    from hoigen.body.skeleton import params_to_local_rotmats
    from hoigen.geometry.rotations import axis_angle_to_matrix, matrix_to_quaternion

    local = params_to_local_rotmats(root, pose_body, pose_hand)
    h = build_humanoid(body)
    d = mujoco.MjData(h.model)
    d.qpos[:3] = trans
    d.qpos[3:7] = matrix_to_quaternion(axis_angle_to_matrix(root))
    d.qpos[h.hinge_qpos] = hinge_angles(local)
    mujoco.mj_kinematics(h.model, d)
    assert np.abs(d.xpos[h.joint_body] - joints).max() < FK_TOLERANCE_M
    assert np.abs(d.xmat[h.joint_body].reshape(-1, 3, 3) - global_R).max() < 1e-6
    back = angles_to_local_rotmats(hinge_angles(local))
    assert np.abs(back[list(ACTUATED_JOINTS)] - local[list(ACTUATED_JOINTS)]).max() < 1e-9


def test_stands_two_seconds_under_pd(body, tracking_setup):
    h = tracking_setup.humanoid
    ref = tracking_setup.reference
    from hoigen.physics.env import TrackingEnv

    env = TrackingEnv(h, ref, 1, terminate=False, threads=1)
    env.reset(torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long))
    d = env.backend.datas[0]
    z0 = float(d.xpos[h.joint_body[0], 2])
    head0 = float(d.xpos[h.joint_body[JOINT_NAMES.index("head")], 2])
    bad = int(mujoco.mjtWarning.mjWARN_BADQACC)
    d.ctrl[:] = ref.hinges[0]
    for _ in range(int(STAND_SECONDS / SIM_TIMESTEP_S)):
        mujoco.mj_step(h.model, d)
    assert d.warning[bad].number == 0  # never diverged
    assert np.isfinite(d.qpos).all()
    assert z0 - STAND_PELVIS_DROP_M < d.xpos[h.joint_body[0], 2] < z0 + 0.01
    assert abs(d.xpos[h.joint_body[JOINT_NAMES.index("head")], 2] - head0) < STAND_PELVIS_DROP_M
    assert np.abs(d.qvel).max() < 1.0  # at rest, not oscillating


def test_box_is_a_free_body_with_its_catalog_mass(run_template, tracking_setup):
    from hoigen.scene.objects import object_geometry
    from hoigen.scene.schema import load_scene

    h = tracking_setup.humanoid
    (box,) = h.objects
    assert box.name == "box" and box.pieces >= 1
    assert h.model.jnt_type[h.model.body_jntadr[box.body_id]] == mujoco.mjtJoint.mjJNT_FREE
    catalog_mass = object_geometry(load_scene(run_template / "scene.json"), "box").mass_kg
    assert np.isclose(box.mass_kg, catalog_mass, rtol=1e-6)
