"""The humanoid's numbers in one table: PD gains, effort limits, joint ranges, armature, density,
collision groups, simulation rates, and the paper's reward weights and PPO hyperparameters."""

from __future__ import annotations

from dataclasses import dataclass

from hoigen.conventions import FPS

# --- time ---------------------------------------------------------------------------------------
SIM_HZ = 120  # physics steps per second (paper: 120 Hz)
CONTROL_HZ = FPS  # one policy step per motion frame (paper: 30 Hz)
SUBSTEPS = SIM_HZ // CONTROL_HZ  # physics steps per control step
SIM_TIMESTEP_S = 1.0 / SIM_HZ
CONTROL_DT_S = 1.0 / CONTROL_HZ

# --- body ---------------------------------------------------------------------------------------
HUMAN_DENSITY_KG_M3 = 1000.0  # whole-body density of a person is ~985-1010 kg/m^3
FLOOR_FRICTION = (1.0, 0.005, 0.0001)  # sliding, torsional, rolling
HAND_FRICTION = (1.2, 0.01, 0.0001)  # skin on cardboard/wood grips a little better than soles
FOOT_HALF_WIDTH_M = 0.045  # soles and toes collide as boxes 9 cm wide (0: the body's capsules)


@dataclass(frozen=True)
class PartGains:
    """PD and limits of one body part's 3 hinges: stiffness_nm_rad (N m / rad), damping_nms_rad
    (N m s / rad), effort_nm (N m, the actuator force limit), range_deg (symmetric hinge range,
    degrees), armature_kgm2 (rotor inertia added to each hinge, kg m^2)."""

    stiffness_nm_rad: float
    damping_nms_rad: float
    effort_nm: float
    range_deg: float
    armature_kgm2: float


# Gains after the public SMPL-X humanoids (PHC, ProtoMotions; REFERENCE.md): legs 800/80, torso
# 1000/100, neck/head/shoulders 500/50, elbows/wrists 300/30, fingers 10/1. Ranges are wide
# (the reference motion decides the pose; limits only stop the simulation from folding a joint
# through itself). Armature keeps the explicit PD stiffness stable at 120 Hz on light links:
# sqrt(kp / armature) / SIM_HZ stays below ~0.6 (toes and fingers are grams to a few hundred).
PART_GAINS: dict[str, PartGains] = {
    "leg": PartGains(800.0, 80.0, 600.0, 160.0, 0.1),
    "foot": PartGains(500.0, 50.0, 300.0, 90.0, 0.1),
    "torso": PartGains(1000.0, 100.0, 600.0, 90.0, 0.1),
    "neck": PartGains(500.0, 50.0, 200.0, 90.0, 0.05),
    "shoulder": PartGains(500.0, 50.0, 300.0, 180.0, 0.05),
    "arm": PartGains(300.0, 30.0, 200.0, 170.0, 0.05),
    "finger": PartGains(10.0, 1.0, 5.0, 120.0, 0.005),
}

# Which part each SMPL-X joint name belongs to (by name fragment, first match wins).
PART_OF_JOINT: tuple[tuple[str, str], ...] = (
    ("index", "finger"), ("middle", "finger"), ("ring", "finger"), ("pinky", "finger"),
    ("thumb", "finger"), ("hip", "leg"), ("knee", "leg"), ("ankle", "foot"), ("foot", "foot"),
    ("spine", "torso"), ("neck", "neck"), ("head", "neck"), ("collar", "shoulder"),
    ("shoulder", "shoulder"), ("elbow", "arm"), ("wrist", "arm"),
)  # fmt: skip


def part_of(joint_name: str) -> str:
    """The PART_GAINS key of an SMPL-X joint name ('left_knee' -> 'leg')."""
    for fragment, part in PART_OF_JOINT:
        if fragment in joint_name:
            return part
    raise KeyError(f"no body part for joint {joint_name!r}")


# --- collisions (contype / conaffinity bits; two geoms collide if either's type meets the
# other's affinity) -------------------------------------------------------------------------------
GROUP_FLOOR = 1
GROUP_BODY = 2  # every capsule that is not a hand's
GROUP_HAND = 4  # palm and finger capsules
GROUP_FURNITURE = 8  # static scene objects
GROUP_OBJECT = 16  # movable objects (free bodies)
COLLIDES_WITH: dict[int, int] = {
    GROUP_FLOOR: GROUP_BODY | GROUP_HAND | GROUP_OBJECT,
    GROUP_BODY: GROUP_FLOOR | GROUP_FURNITURE,
    GROUP_HAND: GROUP_FLOOR | GROUP_OBJECT | GROUP_FURNITURE,
    GROUP_FURNITURE: GROUP_BODY | GROUP_HAND | GROUP_OBJECT,
    GROUP_OBJECT: GROUP_FLOOR | GROUP_HAND | GROUP_FURNITURE | GROUP_OBJECT,
}
# A mesh piece is used as its own convex hull when the hull is at most this much bigger.
HULL_VOLUME_TOLERANCE = 0.15  # fraction of the mesh's volume

# --- reward (paper supplement §C) ---------------------------------------------------------------
REWARD_BODY_WEIGHT = 0.8
REWARD_HAND_WEIGHT = 0.2
REWARD_ENERGY_WEIGHT = 0.05
BODY_ERROR_SCALE = 15.0  # exp(-15 sum w e^2)
HAND_ERROR_SCALE = 5.0  # exp(-5/|F| sum ...)
ENERGY_SCALE_M2_S4 = 900.0  # exp(-sum |a|^2 / 900), a in m/s^2
HAND_NEAR_M = 0.25  # alpha = 1 (object-frame finger error) within this distance of the object
HAND_FAR_M = 1.0  # alpha = 0 (wrist-frame finger error) beyond this distance
# Unnormalized (w_q, w_p) per tracked link, SMPL-X names; "object" is the target object.
BODY_REWARD_WEIGHTS: dict[str, tuple[float, float]] = {
    "pelvis": (1.0, 1.0),
    "spine1": (0.2, 0.2), "spine2": (0.2, 0.2), "spine3": (0.2, 0.2),
    "neck": (0.2, 0.2), "head": (0.2, 0.2),
    "left_collar": (0.1, 0.1), "right_collar": (0.1, 0.1),
    "left_shoulder": (0.2, 0.2), "right_shoulder": (0.2, 0.2),
    "left_elbow": (0.2, 0.2), "right_elbow": (0.2, 0.2),
    "left_wrist": (0.3, 0.3), "right_wrist": (0.3, 0.3),
    "left_hip": (0.5, 0.5), "right_hip": (0.5, 0.5),
    "left_knee": (0.3, 0.3), "right_knee": (0.3, 0.3),
    "left_ankle": (0.2, 0.1), "right_ankle": (0.2, 0.1),
    "object": (1.0, 1.0),
}  # fmt: skip
ENERGY_LINKS = ("left_ankle", "right_ankle", "left_wrist", "right_wrist")  # feet and wrists

# --- episodes -----------------------------------------------------------------------------------
DRIFT_LIMIT_M = 0.5  # an episode ends when the mean body-joint error passes this
FALL_HEIGHT_M = 0.3  # ... or when the pelvis is this far below the reference pelvis (a fall)
MAX_EPISODE_S = 10.0  # longest episode (the reference may end it sooner)
ACTION_SCALE_RAD = 0.5  # policy output 1 moves a PD target this far from the reference angle
# PD targets lead the reference by kv/kp times its joint velocity, so the PD pair drives the joint
# towards the reference angle AND velocity (kp (q* - q) + kv (dq* - dq)) instead of braking every
# joint to rest; 0 turns it off.
VELOCITY_FEEDFORWARD = 1.0
# While the reference hand touches an object, its finger targets curl on by this fraction of the
# grasp's own curl (the grasp's finger angles from the flat rest hand): a kinematic grasp only
# touches the surface, and PD fingers aimed at the surface press with no force, so the object
# slides out. Ramped in and out over GRIP_RAMP_FRAMES. 0 turns it off.
GRIP_CURL = 1.0
GRIP_RAMP_FRAMES = 6
# PD targets also lead by tau / kp, tau the hinge torques that hold the reference pose still
# against gravity (reference.holding_torques): a PD joint otherwise sags until its error pays
# for the load (a crouching knee ~0.1 rad, a reaching arm lets a held box slide down). This
# scales it; 0 turns it off. Torques are clipped to the effort limits.
HOLD_FEEDFORWARD = 1.0
HOLD_DYNAMICS = False  # True: the full inverse dynamics of the reference (accelerations too)
# The feet's moments count as forces this far from the ankle in the least-norm split of the
# body's weight (so the split prefers forces, as a foot's sole spreads them).
FOOT_MOMENT_ARM_M = 0.1
# An object "reached its goal" when its final position is this close to the reference's.
GOAL_TOLERANCE_M = 0.10


# --- PPO (paper supplement §C) ------------------------------------------------------------------
@dataclass
class PPOConfig:
    """The paper's PPO hyperparameters (separate actor and critic learning rates)."""

    actor_lr: float = 5e-6
    critic_lr: float = 1e-4
    gamma: float = 0.95
    lam: float = 0.95
    clip: float = 0.2
    num_envs: int = 2048
    steps_per_env: int = 8  # buffer 2048 x 8
    batch_size: int = 256
    epochs: int = 5
    entropy_coef: float = 0.0
    init_std: float = 0.2  # initial action noise (in units of ACTION_SCALE_RAD)
    hidden_dims: tuple[int, ...] = (1024, 512)
    max_grad_norm: float = 1.0
    # rsl_rl's clipped value loss (its default) stops the critic's prediction 0.2 (the policy's
    # clip, in return units) from its rollout value each iteration. Our returns are ~17-21
    # (rewards up to 1.05 per step, gamma 0.95), so that is ~1 % of their scale; off.
    clip_value_loss: bool = False
