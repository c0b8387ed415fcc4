"""The one home of hoigen's conventions: axes, units, frame rate, window length, joint topology.

Every other module imports these names; no other module defines them.
"""

from __future__ import annotations

import numpy as np

# --- units and axes ---------------------------------------------------------------------------
# Metres, seconds, radians inside the code; degrees only in human-facing JSON (`yaw`).
# World frame: right-handed, z up, floor at z = 0; +y is "north", +x is "east".
UP = np.array([0.0, 0.0, 1.0])
NORTH = np.array([0.0, 1.0, 0.0])
EAST = np.array([1.0, 0.0, 0.0])
FLOOR_Z = 0.0
GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2

# World directions used by relations (2D unit vectors in the floor plane).
WORLD_DIRECTIONS: dict[str, tuple[float, float]] = {
    "north": (0.0, 1.0),
    "south": (0.0, -1.0),
    "east": (1.0, 0.0),
    "west": (-1.0, 0.0),
}
# Directions in an object's own frame (front is local +y, so its right is local +x).
LOCAL_DIRECTIONS: dict[str, tuple[float, float]] = {
    "front": (0.0, 1.0),
    "behind": (0.0, -1.0),
    "right": (1.0, 0.0),
    "left": (-1.0, 0.0),
}

# Objects: origin at the centre of the bottom face of the bounding box, canonical front local +y.
OBJECT_FRONT = np.array([0.0, 1.0, 0.0])
# Scene-level yaw (degrees in JSON) rotates about +z, counter-clockwise seen from above.
# yaw 0 faces +y (north); yaw 90 faces -x (west). The human uses the same convention.


def facing_vector(yaw_rad: float | np.ndarray) -> np.ndarray:
    """Unit 2D heading (..., 2) of something with scene yaw `yaw_rad` (front = local +y)."""
    yaw = np.asarray(yaw_rad, dtype=float)
    return np.stack([-np.sin(yaw), np.cos(yaw)], axis=-1)


def yaw_of_vector(direction_xy: np.ndarray) -> np.ndarray:
    """Scene yaw (radians) whose facing_vector points along `direction_xy` (..., 2)."""
    d = np.asarray(direction_xy, dtype=float)
    return np.arctan2(-d[..., 0], d[..., 1])


# --- time ---------------------------------------------------------------------------------------
FPS = 30
WINDOW_FRAMES = 120  # one diffusion window, 4 s
WAYPOINT_EVERY_FRAMES = 30  # the motion models take one waypoint every 30 frames
MAX_WAYPOINT_SPACING_M = 1.0

# --- body ---------------------------------------------------------------------------------------
# Distances the procedural blocks are tuned for are given for a body of this stature and scale
# with body.height_m / REFERENCE_HEIGHT_M.
REFERENCE_HEIGHT_M = 1.70
# The body's rest frame is SMPL-X's canonical frame: y up, facing +z, the body's left on +x.
# `root_orient` in motion files therefore includes the turn from that frame into the z-up world;
# BODY_TO_WORLD is the root rotation of a person standing upright facing +y (scene yaw 0).
BODY_TO_WORLD = np.array(
    [
        [-1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
    ]
)

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "jaw", "left_eye_smplhf", "right_eye_smplhf",
    "left_index1", "left_index2", "left_index3",
    "left_middle1", "left_middle2", "left_middle3",
    "left_pinky1", "left_pinky2", "left_pinky3",
    "left_ring1", "left_ring2", "left_ring3",
    "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3",
    "right_middle1", "right_middle2", "right_middle3",
    "right_pinky1", "right_pinky2", "right_pinky3",
    "right_ring1", "right_ring2", "right_ring3",
    "right_thumb1", "right_thumb2", "right_thumb3",
)
NUM_JOINTS = len(JOINT_NAMES)  # 55
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
    15, 15, 15,
    20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
)

NUM_BODY_JOINTS = 21  # joints 1-21 in `pose_body`
BODY_JOINTS = tuple(range(1, 22))
FACE_JOINTS = (22, 23, 24)  # jaw, eyes: kept at rest by hoigen
FINGER_NAMES = ("index", "middle", "pinky", "ring", "thumb")
JOINTS_PER_FINGER = 3
NUM_HAND_JOINTS = len(FINGER_NAMES) * JOINTS_PER_FINGER  # 15 per hand
LEFT_HAND_JOINTS = tuple(range(25, 40))
RIGHT_HAND_JOINTS = tuple(range(40, 55))
HAND_JOINTS = LEFT_HAND_JOINTS + RIGHT_HAND_JOINTS  # order of the 30 joints in `pose_hand`

# Finger chains, root to tip, per hand: {"left": {"index": (25, 26, 27), ...}, "right": {...}}
FINGER_CHAINS: dict[str, dict[str, tuple[int, int, int]]] = {
    side: {
        finger: tuple(first + 3 * k + j for j in range(3))  # type: ignore[misc]
        for k, finger in enumerate(FINGER_NAMES)
    }
    for side, first in (("left", 25), ("right", 40))
}

SIDES = ("left", "right")  # hand and foot sides, in the order of pose_hand and contacts
HAND_POSE_SIZE = 3 * NUM_HAND_JOINTS  # 45 axis-angle numbers per hand in `pose_hand`


def hand_slice(side: str) -> slice:
    """The columns of one hand in `pose_hand` (..., 90): left then right."""
    k = SIDES.index(side)
    return slice(HAND_POSE_SIZE * k, HAND_POSE_SIZE * (k + 1))


WRIST = {"left": JOINT_INDEX["left_wrist"], "right": JOINT_INDEX["right_wrist"]}
SHOULDER = {"left": JOINT_INDEX["left_shoulder"], "right": JOINT_INDEX["right_shoulder"]}
ANKLE = {"left": JOINT_INDEX["left_ankle"], "right": JOINT_INDEX["right_ankle"]}
FOOT = {"left": JOINT_INDEX["left_foot"], "right": JOINT_INDEX["right_foot"]}  # toe-ball joint
FOOT_JOINTS = (ANKLE["left"], ANKLE["right"], FOOT["left"], FOOT["right"])


def _mirror_indices() -> tuple[int, ...]:
    out = []
    for name in JOINT_NAMES:
        if name.startswith("left_"):
            out.append(JOINT_INDEX["right_" + name[5:]])
        elif name.startswith("right_"):
            out.append(JOINT_INDEX["left_" + name[6:]])
        else:
            out.append(JOINT_INDEX[name])
    return tuple(out)


# MIRROR[i] is the joint that i becomes under a left/right mirror.
MIRROR: tuple[int, ...] = _mirror_indices()

# --- contacts -----------------------------------------------------------------------------------
CONTACT_NAMES = ("left_hand", "right_hand", "left_foot", "right_foot")  # columns of `contacts`
HAND_CONTACT_DISTANCE_M = 0.05  # CHOIS: hand-object contact under 5 cm
FOOT_CONTACT_HEIGHT_ANKLE_M = 0.08  # foot-sliding thresholds (REFERENCE.md)
FOOT_CONTACT_HEIGHT_TOE_M = 0.04

# --- action texts -----------------------------------------------------------------------------
# The noun of each catalog category in action texts, in the FullBodyManipulation style
# ("lift the box, move the box, put down the box"); other categories read as their id.
CATEGORY_NOUNS: dict[str, str] = {
    "large_box": "box", "small_box": "box", "plastic_box": "box", "box": "box",
    "wood_chair": "chair", "white_chair": "chair", "large_table": "table", "small_table": "table",
    "desk": "desk", "monitor": "monitor", "floor_lamp": "lamp", "clothes_stand": "clothes stand",
    "tripod": "tripod", "trash_can": "trash can", "suitcase": "suitcase", "tv": "tv",
    "yoga_mat": "yoga mat",
}


def object_noun(category: str) -> str:
    """The noun an action text uses for an object of `category`."""
    return CATEGORY_NOUNS.get(category, category.replace("_", " "))


def action_text(noun: str) -> str:
    """The dataset-style action text of moving one object: "lift the box, move the box, put down the box"."""
    return f"lift the {noun}, move the {noun}, put down the {noun}"


# --- files -------------------------------------------------------------------------------------
MOTION_FILE_VERSION = 1
# The files of a plan / run folder (DESIGN §3); every stage and reader takes the names from here.
PLAN_FILE = "plan.json"
PLAN_PICTURE = "plan.png"
SCENE_FILE = "scene.json"  # the copy of the input scene that `plan` writes beside plan.json
MOTION_FILE = "motion.npz"
TRACKED_FILE = "tracked.npz"
GLB_FILE = "motion.glb"
PREVIEW_FILE = "preview.mp4"
RUN_MANIFEST = "run.json"
BATCH_FILE = "batch.json"  # the rows of `hoigen batch`, beside its run folders

# Seeds a user may give (--seed): every random generator we use (numpy, torch) takes these.
MAX_SEED = 2**31 - 1
