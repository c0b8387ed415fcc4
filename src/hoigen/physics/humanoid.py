"""The simulated scene built with `mujoco.MjSpec`: a humanoid with a body per joint (fingers
included) from a BodyModel's capsules, position-actuated hinges, furniture and free objects.

Body frames keep the body model's rest-frame axes (y up, facing +z), so a MuJoCo body's world
rotation is the FK global rotation of its joint and the hinge angles of a joint are the
intrinsic x-y-z Euler angles of its local rotation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from hoigen.conventions import (
    FACE_JOINTS,
    FOOT_JOINTS,
    GRAVITY,
    JOINT_NAMES,
    NUM_JOINTS,
    PARENTS,
    WRIST,
)
from hoigen.errors import HoigenError
from hoigen.physics.constants import (
    COLLIDES_WITH,
    FLOOR_FRICTION,
    FOOT_HALF_WIDTH_M,
    GROUP_BODY,
    GROUP_FLOOR,
    GROUP_FURNITURE,
    GROUP_HAND,
    GROUP_OBJECT,
    HAND_FRICTION,
    HULL_VOLUME_TOLERANCE,
    HUMAN_DENSITY_KG_M3,
    PART_GAINS,
    SIM_TIMESTEP_S,
    part_of,
)

HINGE_AXES = ("x", "y", "z")
# Joints with hinges: all but the pelvis (free joint) and the face (kept at rest by hoigen).
ACTUATED_JOINTS: tuple[int, ...] = tuple(j for j in range(1, NUM_JOINTS) if j not in FACE_JOINTS)
NUM_HINGES = 3 * len(ACTUATED_JOINTS)


def _is_hand_joint(j: int) -> bool:
    """Whether joint j's capsules are hand capsules (wrist: the palm; the finger phalanges)."""
    if j in (WRIST["left"], WRIST["right"]):
        return True
    return j in ACTUATED_JOINTS and part_of(JOINT_NAMES[j]) == "finger"


@dataclass(eq=False)
class SimObject:
    """A movable object of the simulation: name, body id, qpos / qvel addresses of its free joint,
    mass_kg, size (3,) bbox in its frame (metres), convex pieces it was built from."""

    name: str
    body_id: int
    qpos_adr: int
    qvel_adr: int
    mass_kg: float
    size: np.ndarray
    pieces: int


@dataclass(eq=False)
class Humanoid:
    """A compiled simulation and where things are in it.

    model: mujoco.MjModel; joint_body (55,) body id of each SMPL-X joint; hinge_qpos (H,) qpos
    address of hinge h (H = NUM_HINGES, joint-major in ACTUATED_JOINTS order, axes x, y, z);
    hinge_dof (H,) dof addresses; actuators are in hinge order; objects: the movable objects in
    the motion's object order (others are static); static_names: scene objects built as furniture;
    hull_only: names of non-convex pieces approximated by their convex hull (no coacd installed).
    """

    model: mujoco.MjModel
    joint_body: np.ndarray
    hinge_qpos: np.ndarray
    hinge_dof: np.ndarray
    objects: list[SimObject]
    static_names: list[str]
    hull_only: list[str] = field(default_factory=list)

    @property
    def num_actions(self) -> int:
        return int(self.model.nu)

    @property
    def body_mass_kg(self) -> float:
        """Mass of the humanoid (every body under the pelvis)."""
        pelvis = int(self.joint_body[0])
        return float(self.model.body_subtreemass[pelvis])


def _collision(geom, group: int) -> None:
    geom.contype = group
    geom.conaffinity = COLLIDES_WITH[group]


def convex_pieces(mesh: trimesh.Trimesh) -> tuple[list[trimesh.Trimesh], bool]:
    """Convex pieces of a mesh: each connected component that is (nearly) convex is its own hull;
    otherwise CoACD's decomposition when `coacd` is installed, else the component's hull.

    Returns (pieces, exact): exact is False when a non-convex part had to become its hull.
    """
    pieces: list[trimesh.Trimesh] = []
    exact = True
    for part in mesh.split(only_watertight=False) or [mesh]:
        hull = part.convex_hull
        volume = abs(part.volume) if part.is_watertight else 0.0
        if volume > 0 and hull.volume <= (1.0 + HULL_VOLUME_TOLERANCE) * volume:
            pieces.append(hull)
            continue
        try:
            import coacd
        except ImportError:
            pieces.append(hull)
            exact = False
            continue
        for verts, faces in coacd.run_coacd(coacd.Mesh(part.vertices, part.faces)):
            pieces.append(trimesh.Trimesh(verts, faces).convex_hull)
    return pieces, exact


def _add_mesh_geoms(spec, parent, name: str, pieces, group: int, pos=None, quat=None, density=None):
    for i, piece in enumerate(pieces):
        mesh_name = f"{name}_piece{i}"
        mesh = spec.add_mesh(name=mesh_name)
        mesh.uservert = np.asarray(piece.vertices, dtype=float).ravel().tolist()
        mesh.userface = np.asarray(piece.faces, dtype=np.int32).ravel().tolist()
        kw = {}
        if pos is not None:
            kw["pos"] = pos
        if quat is not None:
            kw["quat"] = quat
        if density is not None:
            kw["density"] = density
        geom = parent.add_geom(name=mesh_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name, **kw)
        _collision(geom, group)
        geom.friction = HAND_FRICTION


def build_humanoid(body, scene=None, object_names=(), object_poses=None) -> Humanoid:
    """The simulation of `body` (BodyModel) in `scene` (or on a bare floor).

    object_names: the motion's objects (K,); those not `static` become free bodies with their
    catalog mass; every other scene object is furniture at its pose in `object_poses` (name ->
    (position (3,), rotation (3, 3))) or, missing there, its scene pose.
    """
    from hoigen.scene.objects import object_geometry

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = SIM_TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = np.asarray(GRAVITY, dtype=float)
    world = spec.worldbody
    floor = world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05])
    _collision(floor, GROUP_FLOOR)
    floor.friction = FLOOR_FRICTION

    offsets = body.rest_offsets.detach().cpu().double().numpy()
    caps = body.capsules
    cap_joint = caps.joint.cpu().numpy()
    cap_start = caps.start.detach().cpu().double().numpy()
    cap_end = caps.end.detach().cpu().double().numpy()
    cap_radius = caps.radius.detach().cpu().double().numpy()
    bodies = {}
    for j in range(NUM_JOINTS):
        name = JOINT_NAMES[j]
        parent = world if j == 0 else bodies[PARENTS[j]]
        b = parent.add_body(name=name, pos=[0.0, 0.0, 1.0] if j == 0 else offsets[j].tolist())
        bodies[j] = b
        if j == 0:
            b.add_freejoint(name="root")
        elif j in ACTUATED_JOINTS:
            gains = PART_GAINS[part_of(name)]
            lim = np.deg2rad(gains.range_deg)
            for axis_name, axis in zip(HINGE_AXES, np.eye(3)):
                b.add_joint(name=f"{name}_{axis_name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis.tolist(),
                            range=[-lim, lim], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                            armature=gains.armature_kgm2)
        hand = _is_hand_joint(j)
        for c in np.flatnonzero(cap_joint == j):
            a, e, r = cap_start[c], cap_end[c], float(cap_radius[c])
            if j in FOOT_JOINTS and FOOT_HALF_WIDTH_M > 0 and abs(e - a)[1] < 1e-9:
                # A sole or toe capsule (lying along the foot) collides as a flat box as wide as a
                # foot: a capsule rests on a line and rolls sideways under one-legged stance. The
                # box carries the capsule's mass, so the humanoid weighs what its capsules weigh.
                lo, hi = np.minimum(a, e) - r, np.maximum(a, e) + r
                half = (hi - lo) / 2
                half[0] = FOOT_HALF_WIDTH_M
                volume = np.pi * r**2 * float(np.linalg.norm(e - a)) + 4.0 / 3.0 * np.pi * r**3
                geom = b.add_geom(name=caps.names[c], type=mujoco.mjtGeom.mjGEOM_BOX, pos=((lo + hi) / 2).tolist(),
                                  size=half.tolist(), mass=HUMAN_DENSITY_KG_M3 * volume)
            else:
                geom = b.add_geom(name=caps.names[c], type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                  fromto=np.concatenate([a, e]).tolist(), size=[r, 0.0, 0.0],
                                  density=HUMAN_DENSITY_KG_M3)
            _collision(geom, GROUP_HAND if hand else GROUP_BODY)
            if hand:
                geom.friction = HAND_FRICTION
    for j in ACTUATED_JOINTS:
        gains = PART_GAINS[part_of(JOINT_NAMES[j])]
        for axis_name in HINGE_AXES:
            act = spec.add_actuator(name=f"{JOINT_NAMES[j]}_{axis_name}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                    target=f"{JOINT_NAMES[j]}_{axis_name}")
            act.set_to_position(kp=gains.stiffness_nm_rad, kv=gains.damping_nms_rad)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-gains.effort_nm, gains.effort_nm]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    names = [str(n) for n in object_names]
    movable, static, hull_only = [], [], []
    poses = dict(object_poses or {})
    if scene is not None:
        for obj in scene.objects:
            geo = object_geometry(scene, obj)
            pieces, exact = convex_pieces(geo.mesh)
            if not exact:
                hull_only.append(obj.name)
            if obj.name in names and not obj.static:
                volume = sum(p.volume for p in pieces)
                b = world.add_body(name=f"object:{obj.name}")
                b.add_freejoint(name=f"object:{obj.name}")
                _add_mesh_geoms(spec, b, f"object:{obj.name}", pieces, GROUP_OBJECT,
                                density=geo.mass_kg / max(volume, 1e-9))
                movable.append((obj.name, geo))
            else:
                pos, rot = poses.get(obj.name, (None, None))
                if pos is None:
                    from hoigen.geometry.rotations import rot_z

                    pos, rot = np.asarray(obj.position, dtype=float), np.asarray(rot_z(obj.yaw_rad), dtype=float)
                quat = Rotation.from_matrix(rot).as_quat(scalar_first=True)
                _add_mesh_geoms(spec, world, f"furniture:{obj.name}", pieces, GROUP_FURNITURE,
                                pos=np.asarray(pos, float).tolist(), quat=quat.tolist())
                static.append(obj.name)
    missing = [n for n in names if scene is None or n not in scene.object_names]
    if missing:
        raise HoigenError(f"the motion moves {', '.join(missing)}, which the scene does not have; "
                          "track the motion with the scene it was made in.")
    try:
        model = spec.compile()
    except ValueError as err:  # a bug in what we built, or a degenerate user mesh
        raise HoigenError(f"MuJoCo could not build the simulation ({err}); check the scene's meshes.") from err

    joint_body = np.array([model.body(JOINT_NAMES[j]).id for j in range(NUM_JOINTS)])
    hinge_names = [f"{JOINT_NAMES[j]}_{a}" for j in ACTUATED_JOINTS for a in HINGE_AXES]
    hinge_qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in hinge_names])
    hinge_dof = np.array([model.jnt_dofadr[model.joint(n).id] for n in hinge_names])
    order = {n: i for i, n in enumerate(names)}
    sim_objects = []
    for name, geo in sorted(movable, key=lambda item: order[item[0]]):
        jid = model.joint(f"object:{name}").id
        bid = model.body(f"object:{name}").id
        sim_objects.append(SimObject(name, bid, int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid]),
                                     float(model.body_subtreemass[bid]), np.asarray(geo.size, float),
                                     sum(1 for g in range(model.ngeom) if model.geom_bodyid[g] == bid)))
    return Humanoid(model, joint_body, hinge_qpos, hinge_dof, sim_objects, static, hull_only)


def hinge_angles(local_R: np.ndarray) -> np.ndarray:
    """Hinge angles (..., H) of local joint rotations (..., 55, 3, 3): intrinsic x-y-z Euler
    angles of each ACTUATED_JOINTS rotation, the order of `Humanoid.hinge_qpos`."""
    R = np.asarray(local_R, dtype=float)[..., list(ACTUATED_JOINTS), :, :]
    batch = R.shape[:-2]
    angles = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler("XYZ")
    return angles.reshape(*batch[:-1], 3 * len(ACTUATED_JOINTS))


def angles_to_local_rotmats(angles: np.ndarray) -> np.ndarray:
    """Local rotations (..., 55, 3, 3) of hinge angles (..., H); pelvis and face joints identity."""
    a = np.asarray(angles, dtype=float)
    batch = a.shape[:-1]
    out = np.broadcast_to(np.eye(3), (*batch, NUM_JOINTS, 3, 3)).copy()
    mats = Rotation.from_euler("XYZ", a.reshape(-1, 3)).as_matrix().reshape(*batch, len(ACTUATED_JOINTS), 3, 3)
    out[..., list(ACTUATED_JOINTS), :, :] = mats
    return out
