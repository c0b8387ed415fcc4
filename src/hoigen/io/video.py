"""MP4 preview of a motion, rendered offscreen with MuJoCo: the body as capsules, the scene's
objects as meshes, a checkered floor, a camera that follows the action, contacts marked in colour.

Hands turn red while their contact label is 1, feet turn green while planted; a small bar in the
top-left corner shows the four labels (left hand, right hand, left foot, right foot).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless by default; must precede importing mujoco

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hoigen.conventions import FPS
from hoigen.errors import HoigenError
from hoigen.geometry.rotations import matrix_to_quaternion
from hoigen.io.atomic import atomic_path, check_writable
from hoigen.io.rundir import (
    ObjectTrack,
    capsule_frames,
    contact_capsule_masks,
    floor_outline,
    object_tracks,
)

if TYPE_CHECKING:
    from hoigen.body.skeleton import BodyModel
    from hoigen.io.motion import Motion
    from hoigen.scene.schema import Scene

DEFAULT_FPS = 15
DEFAULT_SIZE = (640, 360)  # width, height in pixels
MIN_SIZE_PX = 32
MAX_SIZE_PX = 4096  # per side: beyond this the offscreen buffer and H.264 levels give out
VIDEO_SUFFIXES = (".mp4",)

BODY_RGBA = (0.85, 0.62, 0.48, 1.0)
HAND_CONTACT_RGBA = (0.90, 0.12, 0.12, 1.0)
FOOT_CONTACT_RGBA = (0.15, 0.75, 0.25, 1.0)
OBJECT_RGBA = (0.40, 0.55, 0.80, 1.0)
STATIC_OBJECT_RGBA = (0.60, 0.60, 0.62, 1.0)
FLOOR_CHECKER_RGB = ((0.90, 0.88, 0.84), (0.74, 0.72, 0.68))
FLOOR_CHECKER_PER_M = 2.0  # texture repeats per metre of plane size (squares of 0.5 m)

# Camera: looks at the midpoint of the pelvis and the active object from a 3/4 side view.
CAMERA_ELEVATION_DEG = -22.0
CAMERA_SIDE_OFFSET_DEG = 25.0  # turn from a pure side view towards the person's front
CAMERA_MIN_DISTANCE_M = 3.0
CAMERA_SPREAD_GAIN = 1.3  # extra distance per metre between pelvis and object
CAMERA_MAX_DISTANCE_M = 9.0
CAMERA_SMOOTHING_S = 0.7  # Gaussian sigma of the camera path
LOOKAT_PELVIS_WEIGHT = 0.75  # height of the look-at point: mostly the pelvis's
CAMERA_MIN_TRAVEL_M = 0.3  # below this the view is set by the person's facing, not the path

# Contact bar overlay (pixels).
BAR_MARGIN_PX = 8
BAR_BOX_PX = 14
BAR_LABELS = ("LH", "RH", "LF", "RF")  # conventions.CONTACT_NAMES order


def render_video(
    motion: Motion,
    body: BodyModel,
    scene: Scene | None,
    path: str | os.PathLike,
    fps: int = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render `motion` in `scene` to an H.264 MP4 at `path` (atomic).

    fps: output frame rate (1..30; the 30 fps motion is subsampled); size: (width, height),
    even numbers; progress(done, total) is called after each frame. Returns the path.
    """
    path = check_writable(path, force, suffixes=VIDEO_SUFFIXES)
    width, height = check_video_options(fps, size)
    src = sample_frames(motion.num_frames, fps)
    scene_model = PreviewScene(motion, body, scene, (width, height))
    cameras = follow_camera(motion, scene_model.tracks)
    with scene_model.renderer() as draw:
        _write_mp4(path, force, fps, (draw(int(t), cameras[t]) for t in src), len(src), progress)
    return path


def _write_mp4(path: Path, force: bool, fps: int, frames, total: int,
               progress: Callable[[int, int], None] | None) -> None:
    """Write the (H, W, 3) uint8 `frames` (an iterable of `total`) as an H.264 MP4 at `path`,
    atomically; progress(done, total) after each frame."""
    import imageio.v2 as imageio

    with atomic_path(path, force) as tmp:
        writer = imageio.get_writer(
            str(tmp), format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
            macro_block_size=2, ffmpeg_log_level="error", output_params=["-preset", "veryfast"],
        )
        try:
            for n, frame in enumerate(frames):
                writer.append_data(frame)
                if progress is not None:
                    progress(n + 1, total)
        finally:
            writer.close()


def render_side_by_side(
    reference: Motion,
    tracked: Motion,
    body: BodyModel,
    scene: Scene | None,
    path: str | os.PathLike,
    fps: int = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render the kinematic `reference` (left half) and the simulated `tracked` motion (right
    half) side by side into one MP4, both seen by the same camera (the reference's). The two
    motions must have the same number of frames (cut the reference to the tracked clip first).
    size is the whole picture; each half is (width / 2, height)."""
    path = check_writable(path, force)
    width, height = check_video_options(fps, size)
    if width % 4:
        raise HoigenError(f"--size {width}x{height}: a side-by-side video needs a width divisible by 4 "
                          "(two halves of even width); use e.g. 1280x360.")
    if reference.num_frames != tracked.num_frames:
        raise HoigenError(f"the reference has {reference.num_frames} frames but the tracked motion "
                          f"{tracked.num_frames}; track the whole motion or cut the reference to the clip.")
    src = sample_frames(reference.num_frames, fps)
    half = (width // 2, height)
    left = PreviewScene(reference, body, scene, half)
    right = PreviewScene(tracked, body, scene, half)
    cameras = follow_camera(reference, left.tracks)
    with left.renderer() as draw_left, right.renderer() as draw_right:
        _write_mp4(path, force, fps, (np.hstack([draw_left(int(t), cameras[t]), draw_right(int(t), cameras[t])])
                                      for t in src), len(src), progress)
    return path


def sample_frames(num_frames: int, fps: int) -> np.ndarray:
    """Source frame indices (N,) of an output at `fps`: output frame i shows time i / fps.

    N = round(num_frames * fps / FPS) (at least 1), so 60 frames at 15 fps give 30.
    """
    n = max(1, int(round(num_frames * fps / FPS)))
    return np.minimum(np.round(np.arange(n) * FPS / fps).astype(int), num_frames - 1)


def check_video_options(fps, size) -> tuple[int, int]:
    """(width, height) of a valid --size, after checking --fps; HoigenError naming the bad one.
    Called before any work, so that a run refuses bad preview options before its first stage."""
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= fps <= FPS:
        raise HoigenError(f"--fps {fps} is not a whole number from 1 to {FPS}; pick one in that range.")
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise HoigenError(f"--size {size} is not WIDTHxHEIGHT; use e.g. 640x360.") from None
    if not (MIN_SIZE_PX <= width <= MAX_SIZE_PX and MIN_SIZE_PX <= height <= MAX_SIZE_PX) or width % 2 or height % 2:
        raise HoigenError(f"--size {width}x{height}: width and height must be even numbers from {MIN_SIZE_PX} "
                          f"to {MAX_SIZE_PX} pixels (H.264 needs even sizes); use e.g. 640x360.")
    return width, height


# --- the MuJoCo scene ---------------------------------------------------------------------------


@dataclass
class CameraPose:
    lookat: np.ndarray  # (3,) metres
    distance: float
    azimuth_deg: float
    elevation_deg: float


class PreviewScene:
    """A MuJoCo model with one mocap body per capsule and per object, posed frame by frame."""

    def __init__(self, motion: Motion, body: BodyModel, scene: Scene | None, size: tuple[int, int]):
        import mujoco

        self.motion = motion
        self.size = size
        self.tracks = object_tracks(motion, scene)
        caps = body.capsules
        frames = capsule_frames(body, motion)
        self.cap_pos, self.cap_quat = frames.centre, frames.wxyz
        self.cap_masks = contact_capsule_masks(body)  # (4, L)
        self.contacts = frames.contacts

        spec = mujoco.MjSpec()
        spec.modelname = "hoigen_preview"
        spec.visual.global_.offwidth = max(size[0], 640)
        spec.visual.global_.offheight = max(size[1], 480)
        spec.visual.quality.shadowsize = 2048
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
        spec.visual.headlight.specular = [0.1, 0.1, 0.1]
        spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                         rgb1=[0.78, 0.85, 0.95], rgb2=[0.95, 0.95, 0.97], width=256, height=256)
        spec.add_texture(name="checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                         rgb1=list(FLOOR_CHECKER_RGB[0]), rgb2=list(FLOOR_CHECKER_RGB[1]),
                         width=256, height=256)
        floor_mat = spec.add_material(name="floor", texrepeat=[FLOOR_CHECKER_PER_M] * 2, texuniform=True,
                                      reflectance=0.0)
        floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
        xmin, ymin, xmax, ymax = floor_outline(scene, motion).bounds
        world = spec.worldbody
        world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, material="floor",
                       pos=[(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0],
                       size=[(xmax - xmin) / 2, (ymax - ymin) / 2, 0.1], contype=0, conaffinity=0)
        centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, 4.0]
        world.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=centre,
                        dir=[0.3, 0.2, -1.0], diffuse=[0.6, 0.6, 0.6], castshadow=True)

        radii, lengths = frames.radius, frames.length
        for c, name in enumerate(caps.names):
            b = world.add_body(name=f"cap_{name}", mocap=True, pos=self.cap_pos[0, c], quat=self.cap_quat[0, c])
            b.add_geom(name=f"cap_{name}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                       size=[radii[c], max(lengths[c] / 2, 1e-6), 0.0], rgba=list(BODY_RGBA),
                       contype=0, conaffinity=0)
        self.obj_quat = []
        for track in self.tracks:
            quat = np.asarray(matrix_to_quaternion(track.rot))
            self.obj_quat.append(quat)
            mesh = spec.add_mesh(name=f"mesh_{track.name}",
                                 uservert=np.asarray(track.mesh.vertices, float).ravel().tolist(),
                                 userface=np.asarray(track.mesh.faces, int).ravel().tolist())
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            b = world.add_body(name=f"obj_{track.name}", mocap=True, pos=track.trans[0], quat=quat[0])
            b.add_geom(name=f"obj_{track.name}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh_{track.name}",
                       rgba=list(STATIC_OBJECT_RGBA if track.static else OBJECT_RGBA),
                       contype=0, conaffinity=0)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._cap_mocap = np.array([m.body_mocapid[m.body(f"cap_{n}").id] for n in caps.names])
        self._cap_geom = np.array([m.geom(f"cap_{n}").id for n in caps.names])
        self._obj_mocap = [m.body_mocapid[m.body(f"obj_{t.name}").id] for t in self.tracks]

    def pose(self, t: int) -> None:
        """Put the capsules and objects at motion frame `t` and colour contacts."""
        import mujoco

        d, m = self.data, self.model
        d.mocap_pos[self._cap_mocap] = self.cap_pos[t]
        d.mocap_quat[self._cap_mocap] = self.cap_quat[t]
        for k, track in enumerate(self.tracks):
            d.mocap_pos[self._obj_mocap[k]] = track.trans[t]
            d.mocap_quat[self._obj_mocap[k]] = self.obj_quat[k][t]
        rgba = np.tile(np.asarray(BODY_RGBA, np.float32), (len(self._cap_geom), 1))
        for label, colour in ((0, HAND_CONTACT_RGBA), (1, HAND_CONTACT_RGBA),
                              (2, FOOT_CONTACT_RGBA), (3, FOOT_CONTACT_RGBA)):
            if self.contacts[t, label]:
                rgba[self.cap_masks[label]] = colour
        m.geom_rgba[self._cap_geom] = rgba
        mujoco.mj_kinematics(m, d)

    def renderer(self):
        """Context manager yielding draw(t, camera) -> (H, W, 3) uint8 frame."""
        import contextlib

        import mujoco

        @contextlib.contextmanager
        def ctx():
            width, height = self.size
            try:
                r = mujoco.Renderer(self.model, height=height, width=width)
            except Exception as err:  # no GL: say which system packages fix it
                raise HoigenError(
                    f"MuJoCo cannot open an offscreen GL context (MUJOCO_GL="
                    f"{os.environ.get('MUJOCO_GL')}: {err}); install EGL "
                    "(`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`) or OSMesa "
                    "(`apt-get install libosmesa6`, then MUJOCO_GL=osmesa).") from err
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE

            def draw(t: int, pose: CameraPose) -> np.ndarray:
                self.pose(t)
                cam.lookat[:] = pose.lookat
                cam.distance = pose.distance
                cam.azimuth = pose.azimuth_deg
                cam.elevation = pose.elevation_deg
                r.update_scene(self.data, camera=cam)
                frame = r.render().copy()
                draw_contact_bar(frame, self.contacts[t])
                return frame

            try:
                yield draw
            finally:
                r.close()

        return ctx()


def draw_contact_bar(frame: np.ndarray, labels: np.ndarray) -> None:
    """Draw four boxes (filled while the label is 1) with LH RH LF RF captions, in place."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    x = BAR_MARGIN_PX
    on_colours = (HAND_CONTACT_RGBA, HAND_CONTACT_RGBA, FOOT_CONTACT_RGBA, FOOT_CONTACT_RGBA)
    for on, caption, colour in zip(labels, BAR_LABELS, on_colours):
        fill = tuple(int(255 * c) for c in colour[:3]) if on else (235, 235, 235)
        box = (x, BAR_MARGIN_PX, x + BAR_BOX_PX, BAR_MARGIN_PX + BAR_BOX_PX)
        d.rectangle(box, fill=fill, outline=(40, 40, 40))
        d.text((x + BAR_BOX_PX + 3, BAR_MARGIN_PX + 1), caption, fill=(20, 20, 20))
        x += BAR_BOX_PX + 24
    frame[...] = np.asarray(img)


# --- camera ---------------------------------------------------------------------------------------


def active_objects(motion: Motion, tracks: list[ObjectTrack]) -> np.ndarray:
    """(T,) index into `tracks` of the object each frame is about (-1: none).

    From the segments (the object a navigation walks to or an interaction handles); frames no
    segment names take the nearest following (else preceding) named object.
    """
    T = motion.num_frames
    names = [t.name for t in tracks]
    active = np.full(T, -1)
    for seg in motion.segments:
        frames, obj = seg.get("frames"), seg.get("object")
        if obj not in names or not isinstance(frames, (list, tuple)) or len(frames) != 2:
            continue
        try:
            lo, hi = max(int(frames[0]), 0), min(int(frames[1]), T)
        except (TypeError, ValueError):
            continue
        active[lo:hi] = names.index(obj)
    if (active >= 0).any():
        idx = np.arange(T)
        known = idx[active >= 0]
        nxt = np.searchsorted(known, idx).clip(max=len(known) - 1)
        fill = np.where(known[nxt] >= idx, active[known[nxt]], active[known[-1]])
        active = np.where(active >= 0, active, fill)
    return active


def follow_camera(motion: Motion, tracks: list[ObjectTrack]) -> list[CameraPose]:
    """One camera pose per motion frame, smoothed over CAMERA_SMOOTHING_S."""
    from scipy.ndimage import gaussian_filter1d

    pelvis = np.asarray(motion.joints[:, 0], dtype=float)
    T = len(pelvis)
    active = active_objects(motion, tracks)
    target = pelvis.copy()
    spread = np.zeros(T)
    for k, track in enumerate(tracks):
        sel = active == k
        if not sel.any():
            continue
        centre_local = np.asarray(track.mesh.bounds, float).mean(0)
        centre = track.trans[sel] + track.rot[sel] @ centre_local
        target[sel] = (pelvis[sel] + centre) / 2
        # Keep the eye near chest height: the object's centre may be near the floor.
        target[sel, 2] = LOOKAT_PELVIS_WEIGHT * pelvis[sel, 2] + (1 - LOOKAT_PELVIS_WEIGHT) * centre[:, 2]
        spread[sel] = np.linalg.norm((pelvis[sel] - centre)[:, :2], axis=-1)
    sigma = CAMERA_SMOOTHING_S * FPS
    target = gaussian_filter1d(target, sigma, axis=0, mode="nearest")
    distance = np.clip(CAMERA_MIN_DISTANCE_M + CAMERA_SPREAD_GAIN * spread, None, CAMERA_MAX_DISTANCE_M)
    distance = gaussian_filter1d(distance, sigma, mode="nearest")
    azimuth = _view_azimuth_deg(motion)
    return [CameraPose(target[t], float(distance[t]), azimuth, CAMERA_ELEVATION_DEG) for t in range(T)]


def _view_azimuth_deg(motion: Motion) -> float:
    """Azimuth (MuJoCo: viewing direction, degrees from +x) that sees the path side-on, turned
    towards the person's front."""
    from hoigen.geometry.rotations import axis_angle_to_matrix

    xy = np.asarray(motion.trans[:, :2], dtype=float)
    R = np.asarray(axis_angle_to_matrix(np.asarray(motion.root_orient, dtype=float)))
    facing = R[:, :2, 2].mean(0)  # body rest +z is the front
    if np.linalg.norm(facing) < 1e-6:
        facing = np.array([0.0, 1.0])
    facing /= np.linalg.norm(facing)
    centred = xy - xy.mean(0)
    if np.ptp(xy, axis=0).max() >= CAMERA_MIN_TRAVEL_M:
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        axis = vt[0]
        view = np.array([-axis[1], axis[0]])
        if view @ facing > 0:  # look at the person's front, not the back
            view = -view
        towards_front = view[1] * facing[0] - view[0] * facing[1]  # cross(view, -facing)
        turn = np.radians(CAMERA_SIDE_OFFSET_DEG) * (1.0 if towards_front >= 0 else -1.0)
        c, s = np.cos(turn), np.sin(turn)
        view = np.array([c * view[0] - s * view[1], s * view[0] + c * view[1]])
    else:
        c, s = np.cos(np.radians(CAMERA_SIDE_OFFSET_DEG)), np.sin(np.radians(CAMERA_SIDE_OFFSET_DEG))
        view = -np.array([c * facing[0] - s * facing[1], s * facing[0] + c * facing[1]])
    return float(np.degrees(np.arctan2(view[1], view[0])))

