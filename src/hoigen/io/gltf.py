"""GLB export of a motion: the body as an animated joint hierarchy with a capsule mesh per link,
the scene's objects (animated where they move) and the floor, ready for Blender or three.js.

Layout (node indices in the file): 0 = "world" (turns hoigen's z-up world into glTF's y-up),
then the 55 joints in conventions order (translation = rest offset, rotation keyframes = local
joint rotations; the pelvis also has translation keyframes = trans), then one capsule node per
body capsule (a child of the joint that holds it), then one node per scene object, then "floor".
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pygltflib
import trimesh

from hoigen.conventions import FPS, JOINT_NAMES, NUM_JOINTS, PARENTS
from hoigen.geometry.rotations import matrix_to_quaternion
from hoigen.io.atomic import atomic_path
from hoigen.io.rundir import floor_outline, floor_slab, object_tracks, z_to_quat

if TYPE_CHECKING:
    from hoigen.body.skeleton import BodyModel
    from hoigen.io.motion import Motion
    from hoigen.scene.schema import Scene

# glTF is y-up: a world point (x, y, z) becomes (x, z, -y), a -90 degree turn about x.
GLTF_FROM_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
CAPSULE_SECTIONS = (12, 6)  # trimesh capsule count: around the axis, along each hemisphere
FLOOR_THICKNESS_M = 0.02  # the floor slab's top is at z = 0
BODY_RGBA = (0.85, 0.62, 0.48, 1.0)
OBJECT_RGBA = (0.45, 0.58, 0.78, 1.0)
STATIC_OBJECT_RGBA = (0.62, 0.62, 0.62, 1.0)
FLOOR_RGBA = (0.80, 0.78, 0.74, 1.0)
WORLD_NODE = 0
FIRST_JOINT_NODE = 1


def expected_node_count(body: BodyModel, n_objects: int) -> int:
    """Nodes export_glb writes: world + 55 joints + one per capsule + objects + floor."""
    return 1 + NUM_JOINTS + len(body.capsules) + n_objects + 1


def export_glb(motion: Motion, body: BodyModel, scene: Scene | None, path: str | os.PathLike,
               force: bool = False) -> Path:
    """Write `motion` (with `scene`'s objects and floor) as a binary glTF to `path`, atomically.

    The animation has one keyframe per motion frame at t = frame / FPS (LINEAR), so it lasts
    (T - 1) / FPS seconds.
    """
    gltf = build_gltf(motion, body, scene)
    with atomic_path(path, force) as tmp:
        gltf.save_binary(str(tmp))
    return Path(path)


def build_gltf(motion: Motion, body: BodyModel, scene: Scene | None) -> pygltflib.GLTF2:
    """The glTF document (with its binary blob set) that export_glb writes."""
    from hoigen.body.skeleton import params_to_local_rotmats

    b = _Builder()
    T = len(motion.trans)
    times = np.arange(T, dtype=np.float32) / np.float32(FPS)
    local_R = params_to_local_rotmats(motion.root_orient, motion.pose_body, motion.pose_hand)
    quats = _xyzw(local_R)  # (T, 55, 4)
    offsets = body.rest_offsets.detach().cpu().double().numpy()
    trans = np.asarray(motion.trans, dtype=float)

    world = b.node("world", rotation=_xyzw(GLTF_FROM_WORLD))
    joint_nodes = []
    for j, name in enumerate(JOINT_NAMES):
        t = trans[0] if j == 0 else offsets[j]
        joint_nodes.append(b.node(name, translation=t, rotation=quats[0, j]))
    b.children(world, [joint_nodes[0]])
    for j in range(1, NUM_JOINTS):
        b.children(joint_nodes[PARENTS[j]], [joint_nodes[j]])

    caps = body.capsules
    body_mat = b.material("body", BODY_RGBA)
    starts = caps.start.detach().cpu().double().numpy()
    ends = caps.end.detach().cpu().double().numpy()
    radii = caps.radius.detach().cpu().double().numpy()
    for c, name in enumerate(caps.names):
        seg = ends[c] - starts[c]
        length = float(np.linalg.norm(seg))
        if length > 1e-9:
            mesh = trimesh.creation.capsule(height=length, radius=radii[c], count=list(CAPSULE_SECTIONS))
        else:
            mesh = trimesh.creation.uv_sphere(radius=radii[c], count=list(CAPSULE_SECTIONS))
        m = b.mesh(f"capsule_{name}", mesh, body_mat)
        w, x, y, z = z_to_quat(seg)
        node = b.node(f"capsule_{name}", translation=(starts[c] + ends[c]) / 2,
                      rotation=(x, y, z, w), mesh=m)
        b.children(joint_nodes[int(caps.joint[c])], [node])

    # Objects and floor, in the z-up world under the y-up wrapper.
    obj_mat = b.material("object", OBJECT_RGBA)
    static_mat = b.material("static_object", STATIC_OBJECT_RGBA)
    animated_objects = []
    for track in object_tracks(motion, scene):
        m = b.mesh(track.name, track.mesh, static_mat if track.static else obj_mat)
        node = b.node(track.name, translation=track.trans[0], rotation=_xyzw(track.rot[0]), mesh=m)
        b.children(world, [node])
        if track.moved:
            animated_objects.append((node, track))
    floor = floor_slab(floor_outline(scene, motion), FLOOR_THICKNESS_M)
    floor_node = b.node("floor", mesh=b.mesh("floor", floor, b.material("floor", FLOOR_RGBA)))
    b.children(world, [floor_node])

    # One animation, all channels sharing one time accessor.
    anim = pygltflib.Animation(name="motion", samplers=[], channels=[])
    t_acc = b.accessor(times[:, None], with_minmax=True)

    def channel(node: int, path: str, values: np.ndarray) -> None:
        anim.samplers.append(pygltflib.AnimationSampler(
            input=t_acc, output=b.accessor(values), interpolation=pygltflib.ANIM_LINEAR))
        anim.channels.append(pygltflib.AnimationChannel(
            sampler=len(anim.samplers) - 1,
            target=pygltflib.AnimationChannelTarget(node=node, path=path)))

    channel(joint_nodes[0], "translation", trans)
    for j in range(NUM_JOINTS):
        channel(joint_nodes[j], "rotation", quats[:, j])
    for node, track in animated_objects:
        channel(node, "translation", track.trans)
        channel(node, "rotation", _xyzw(track.rot))
    b.gltf.animations = [anim]
    b.gltf.scenes = [pygltflib.Scene(name="hoigen", nodes=[world])]
    b.gltf.scene = 0
    return b.finish()


# --- helpers --------------------------------------------------------------------------------------


def _xyzw(R: np.ndarray) -> np.ndarray:
    """glTF quaternions (..., 4) = (x, y, z, w) of rotation matrices (..., 3, 3), sign-continuous
    along the first axis so that LINEAR (slerp) keyframes never take the long way round."""
    q = np.asarray(matrix_to_quaternion(np.asarray(R, dtype=float)))
    q = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    if q.ndim >= 2:
        # Flip each key into the hemisphere of the previous one.
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return q


class _Builder:
    """Accumulates nodes, meshes, materials and accessors of one glTF with one binary buffer."""

    def __init__(self) -> None:
        self.gltf = pygltflib.GLTF2(
            asset=pygltflib.Asset(version="2.0", generator="hoigen"),
            nodes=[], meshes=[], materials=[], accessors=[], bufferViews=[], buffers=[],
        )
        self._chunks: list[bytes] = []
        self._size = 0

    def node(self, name: str, translation=None, rotation=None, mesh: int | None = None) -> int:
        node = pygltflib.Node(name=name, mesh=mesh)
        if translation is not None:
            node.translation = [float(v) for v in translation]
        if rotation is not None:
            node.rotation = [float(v) for v in rotation]
        self.gltf.nodes.append(node)
        return len(self.gltf.nodes) - 1

    def children(self, parent: int, kids: list[int]) -> None:
        self.gltf.nodes[parent].children = list(self.gltf.nodes[parent].children or []) + kids

    def material(self, name: str, rgba) -> int:
        self.gltf.materials.append(pygltflib.Material(
            name=name, doubleSided=False,
            pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                baseColorFactor=[float(v) for v in rgba], metallicFactor=0.0, roughnessFactor=0.8),
        ))
        return len(self.gltf.materials) - 1

    def mesh(self, name: str, mesh: trimesh.Trimesh, material: int) -> int:
        pos = self.accessor(np.asarray(mesh.vertices, np.float32), with_minmax=True,
                            target=pygltflib.ARRAY_BUFFER)
        nrm = self.accessor(np.asarray(mesh.vertex_normals, np.float32), target=pygltflib.ARRAY_BUFFER)
        idx = self.accessor(np.asarray(mesh.faces, np.uint32).reshape(-1, 1),
                            target=pygltflib.ELEMENT_ARRAY_BUFFER)
        prim = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=pos, NORMAL=nrm),
                                   indices=idx, material=material)
        self.gltf.meshes.append(pygltflib.Mesh(name=name, primitives=[prim]))
        return len(self.gltf.meshes) - 1

    def accessor(self, data: np.ndarray, with_minmax: bool = False, target: int | None = None) -> int:
        """An accessor over `data` (N, C) float32 or (N, 1) uint32 in its own buffer view."""
        data = np.ascontiguousarray(data)
        if data.dtype != np.uint32:
            data = data.astype(np.float32)
        n, c = data.shape
        ctype = pygltflib.UNSIGNED_INT if data.dtype == np.uint32 else pygltflib.FLOAT
        kind = {1: pygltflib.SCALAR, 2: pygltflib.VEC2, 3: pygltflib.VEC3, 4: pygltflib.VEC4}[c]
        raw = data.tobytes()
        self.gltf.bufferViews.append(pygltflib.BufferView(
            buffer=0, byteOffset=self._size, byteLength=len(raw), target=target))
        self._chunks.append(raw)
        self._size += len(raw)
        pad = (-self._size) % 4  # every view starts 4-byte aligned
        if pad:
            self._chunks.append(b"\0" * pad)
            self._size += pad
        acc = pygltflib.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=ctype,
                                 count=n, type=kind)
        if with_minmax:
            acc.min = [float(v) for v in data.min(0)]
            acc.max = [float(v) for v in data.max(0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def finish(self) -> pygltflib.GLTF2:
        blob = b"".join(self._chunks)
        self.gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
        self.gltf.set_binary_blob(blob)
        return self.gltf
