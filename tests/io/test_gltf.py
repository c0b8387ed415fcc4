"""GLB export: the file re-imports, has the designed node layout, and its animated hierarchy
reproduces the motion's forward kinematics."""

from __future__ import annotations


import numpy as np
import pygltflib
import pytest
import trimesh

from hoigen.conventions import FPS, JOINT_NAMES, NUM_JOINTS
from hoigen.errors import OutputExistsError
from hoigen.geometry.rotations import quaternion_to_matrix
from hoigen.io.gltf import FIRST_JOINT_NODE, GLTF_FROM_WORLD, WORLD_NODE, export_glb
from hoigen.io.rundir import load_run



@pytest.fixture(scope="module")
def exported(tmp_path_factory, run_builder):
    run = load_run(run_builder(tmp_path_factory.mktemp("run")))
    path = export_glb(run.motion, run.body, run.scene, run.path / "motion.glb")
    return run, path, pygltflib.GLTF2().load(str(path))


def _accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_INT: np.uint32}[acc.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    blob = gltf.binary_blob()
    start = view.byteOffset + (acc.byteOffset or 0)
    return np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start).reshape(acc.count, width)


def _node_matrix(node: pygltflib.Node, overrides: dict) -> np.ndarray:
    t = overrides.get("translation", node.translation or [0, 0, 0])
    q = np.asarray(overrides.get("rotation", node.rotation or [0, 0, 0, 1]), dtype=float)
    m = np.eye(4)
    m[:3, :3] = quaternion_to_matrix(np.array([q[3], q[0], q[1], q[2]]))
    m[:3, 3] = t
    return m


def _world_matrices(gltf: pygltflib.GLTF2, frame: int) -> dict[int, np.ndarray]:
    """Global 4x4 of every node at keyframe `frame`, walking the hierarchy from the scene roots."""
    keys: dict[int, dict] = {}
    for ch in gltf.animations[0].channels:
        values = _accessor(gltf, gltf.animations[0].samplers[ch.sampler].output)
        keys.setdefault(ch.target.node, {})[ch.target.path] = values[frame]
    out: dict[int, np.ndarray] = {}

    def visit(i: int, parent: np.ndarray) -> None:
        out[i] = parent @ _node_matrix(gltf.nodes[i], keys.get(i, {}))
        for c in gltf.nodes[i].children or []:
            visit(c, out[i])

    for root in gltf.scenes[gltf.scene].nodes:
        visit(root, np.eye(4))
    return out


def test_node_layout(exported):
    run, _, gltf = exported
    n_caps, n_objects = len(run.body.capsules), len(run.scene.objects)
    assert len(gltf.nodes) == 1 + NUM_JOINTS + n_caps + n_objects + 1 == 123
    assert gltf.nodes[WORLD_NODE].name == "world"
    assert [n.name for n in gltf.nodes[FIRST_JOINT_NODE:FIRST_JOINT_NODE + NUM_JOINTS]] == list(JOINT_NAMES)
    assert {n.name for n in gltf.nodes} >= {"box", "table", "floor"}
    # Every capsule hangs under a joint; the world node holds the pelvis, objects and floor.
    joint_children = {c for n in gltf.nodes[1:1 + NUM_JOINTS] for c in n.children or []}
    assert sum(n.name.startswith("capsule_") and i in joint_children for i, n in enumerate(gltf.nodes)) == n_caps
    assert len(gltf.nodes[WORLD_NODE].children) == 1 + n_objects + 1


def test_animation_length_and_channels(exported):
    run, _, gltf = exported
    T = run.motion.num_frames
    (anim,) = gltf.animations
    times = _accessor(gltf, anim.samplers[0].input)[:, 0]
    assert len(times) == T
    assert gltf.accessors[anim.samplers[0].input].max[0] == pytest.approx((T - 1) / FPS, abs=1e-6)
    # 55 joint rotations + pelvis translation + the moved box (translation, rotation); the static
    # table has none.
    assert len(anim.channels) == NUM_JOINTS + 1 + 2
    table = next(i for i, n in enumerate(gltf.nodes) if n.name == "table")
    assert all(ch.target.node != table for ch in anim.channels)


def test_hierarchy_reproduces_fk(exported):
    run, _, gltf = exported
    y_up = np.eye(4)
    y_up[:3, :3] = GLTF_FROM_WORLD
    box = next(i for i, n in enumerate(gltf.nodes) if n.name == "box")
    k = run.motion.object_index("box")
    for frame in (0, 17, run.motion.num_frames - 1):
        world = _world_matrices(gltf, frame)
        gltf_joints = np.stack([world[FIRST_JOINT_NODE + j][:3, 3] for j in range(NUM_JOINTS)])
        fk = run.motion.joints[frame] @ GLTF_FROM_WORLD.T
        assert np.abs(gltf_joints - fk).max() < 1e-3
        box_pose = np.linalg.inv(y_up) @ world[box]
        assert np.abs(box_pose[:3, 3] - run.motion.object_trans[k, frame]).max() < 1e-4
        assert np.abs(box_pose[:3, :3] - run.motion.object_rot[k, frame]).max() < 1e-4


def test_y_up_and_trimesh_loads(exported):
    run, path, _ = exported
    scene = trimesh.load(path)
    assert isinstance(scene, trimesh.Scene) and len(scene.geometry) >= 64 + 3
    # Upright: the floor lies in glTF's x-z plane and the body stands along +y.
    lo, hi = scene.bounds
    assert hi[1] == pytest.approx(run.motion.joints[0, :, 2].max() + 0.12, abs=0.12)
    assert lo[1] == pytest.approx(-0.02, abs=1e-3)


def test_refuses_to_overwrite(exported):
    run, path, _ = exported
    with pytest.raises(OutputExistsError):
        export_glb(run.motion, run.body, run.scene, path)
    export_glb(run.motion, run.body, run.scene, path, force=True)
