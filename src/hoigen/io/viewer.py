"""Interactive browser viewer for a run folder (viser): the scene's objects and floor, the body as
capsules posed per frame, contacts coloured, planned paths, and playback controls.

`build_viewer` starts the server and returns at once (tests use it); `ViewerApp.serve_forever`
blocks for the CLI until Ctrl-C.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from hoigen.conventions import CONTACT_NAMES, FPS
from hoigen.errors import HoigenError
from hoigen.geometry.rotations import matrix_to_quaternion
from hoigen.io.rundir import (
    RunDir,
    capsule_frames,
    contact_capsule_masks,
    floor_outline,
    floor_slab,
    load_run,
    object_tracks,
    reference_clip,
)

if TYPE_CHECKING:
    import viser

    from hoigen.io.motion import Motion

DEFAULT_PORT = 8080
DEFAULT_HOST = "127.0.0.1"
BODY_RGB = (214, 140, 100)
TRACKED_BODY_RGB = (140, 190, 230)
HAND_CONTACT_RGB = (230, 30, 30)
FOOT_CONTACT_RGB = (40, 190, 64)
OBJECT_RGB = (70, 110, 190)
STATIC_OBJECT_RGB = (128, 128, 134)
FLOOR_RGB = (196, 188, 174)
ENVIRONMENT_INTENSITY = 0.45  # viser's default (1.0) washes the colours out
PATH_RGB = {"approach": (40, 120, 230), "carry": (240, 140, 20)}
FLOOR_THICKNESS_M = 0.02
PATH_HEIGHT_M = 0.02  # planned paths float just above the floor
PATH_THICKNESS_M = 0.02
SPEEDS = ("0.25", "0.5", "1", "2")  # playback speed choices (x real time)
PLAYBACK_TICK_S = 1.0 / FPS
CYLINDER_SECTIONS = 16
SPHERE_SUBDIVISIONS = 2


@dataclass
class _BodyFrames:
    """Capsules of one motion over time: cylinders (T, L) and end spheres (T, 2L)."""

    cyl_pos: np.ndarray  # (T, L, 3)
    cyl_wxyz: np.ndarray  # (T, L, 4)
    cyl_scale: np.ndarray  # (L, 3): radius, radius, length
    sph_pos: np.ndarray  # (T, 2L, 3)
    sph_scale: np.ndarray  # (2L,)
    contacts: np.ndarray  # (T, 4) bool


class ViewerApp:
    """A running viewer: `server` (viser.ViserServer), `url`, `frame`, and playback state."""

    def __init__(self, run: RunDir, server: viser.ViserServer, host: str):
        self.run = run
        self.server = server
        self.host = host
        self.port = int(server.get_port())
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._frame_f = 0.0
        self._shown_source = ""
        self._masks = contact_capsule_masks(run.body)  # (4, L)
        kinematic = run.motion if run.tracked is None else reference_clip(run.motion, run.tracked)
        self._motions = {"kinematic": _body_frames(run.body, kinematic)}
        if run.tracked is not None:
            self._motions["tracked"] = _body_frames(run.body, run.tracked)
        self._tracks = {"kinematic": object_tracks(kinematic, run.scene)}
        if run.tracked is not None:
            self._tracks["tracked"] = object_tracks(run.tracked, run.scene)
        self.num_frames = min(m.num_frames for m in (kinematic, run.tracked) if m is not None)
        self._build_scene()
        self._build_gui()
        self.show_frame(0)
        self._thread = threading.Thread(target=self._play_loop, name="hoigen-viewer-playback", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    @property
    def frame(self) -> int:
        return int(self._frame_f)

    @property
    def playing(self) -> bool:
        return bool(self._gui_playing.value)

    @playing.setter
    def playing(self, value: bool) -> None:
        self._gui_playing.value = bool(value)

    @property
    def source(self) -> str:
        """'kinematic' (motion.npz) or 'tracked' (tracked.npz): the motion on show."""
        return "tracked" if self._gui_tracked.value and "tracked" in self._motions else "kinematic"

    @source.setter
    def source(self, value: str) -> None:
        if value not in ("kinematic", "tracked"):
            raise ValueError(f"source must be 'kinematic' or 'tracked', not {value!r}")
        if value == "tracked" and "tracked" not in self._motions:
            raise HoigenError(f"{self.run.path} has no tracked.npz; make one with `hoigen track` or show the "
                              "kinematic motion instead.")
        self._gui_tracked.value = value == "tracked"  # its on_update re-poses

    @property
    def contact_text(self) -> str:
        """The GUI's contact panel (markdown) for the frame on show."""
        return self._gui_contacts.content

    def object_position(self, name: str) -> np.ndarray:
        """(3,) where object `name` is drawn now."""
        return np.asarray(self._object_handles[name].position)

    # --- scene ------------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene, run = self.server.scene, self.run
        scene.set_up_direction("+z")
        scene.configure_environment_map("warehouse", environment_intensity=ENVIRONMENT_INTENSITY)
        floor = floor_slab(floor_outline(run.scene, run.motion), FLOOR_THICKNESS_M)
        scene.add_mesh_simple("/floor", floor.vertices, floor.faces, color=FLOOR_RGB, cast_shadow=False)
        xmin, ymin, xmax, ymax = floor.bounds[:, :2].ravel()[[0, 1, 2, 3]]
        scene.add_grid("/floor_grid", width=float(xmax - xmin), height=float(ymax - ymin), cell_size=0.5,
                       section_size=1.0, position=((xmin + xmax) / 2, (ymin + ymax) / 2, 0.001),
                       plane_opacity=0.0)
        self._object_handles = {}
        for track in self._tracks["kinematic"]:
            handle = scene.add_mesh_simple(
                f"/objects/{track.name}", np.asarray(track.mesh.vertices), np.asarray(track.mesh.faces),
                color=STATIC_OBJECT_RGB if track.static else OBJECT_RGB,
                position=track.trans[0], wxyz=_wxyz(track.rot[0]))
            self._object_handles[track.name] = handle
        self._path_handles = []
        for k, (kind, pts) in enumerate(run.plan.paths() if run.plan is not None else []):
            p3 = np.concatenate([pts, np.full((len(pts), 1), PATH_HEIGHT_M)], -1)
            segs = np.stack([p3[:-1], p3[1:]], 1)
            self._path_handles.append(scene.add_line_segments(
                f"/plan/{k}_{kind}", segs, PATH_RGB[kind], thickness=PATH_THICKNESS_M))
        frames = self._motions["kinematic"]
        cyl = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=CYLINDER_SECTIONS)
        sph = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=1.0)
        L = frames.cyl_pos.shape[1]
        self._cyl = scene.add_batched_meshes_simple(
            "/body/links", cyl.vertices, cyl.faces, batched_wxyzs=frames.cyl_wxyz[0],
            batched_positions=frames.cyl_pos[0], batched_scales=frames.cyl_scale,
            batched_colors=np.tile(np.array(BODY_RGB, np.uint8), (L, 1)), lod="off")
        self._sph = scene.add_batched_meshes_simple(
            "/body/ends", sph.vertices, sph.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (2 * L, 1)),
            batched_positions=frames.sph_pos[0], batched_scales=frames.sph_scale,
            batched_colors=np.tile(np.array(BODY_RGB, np.uint8), (2 * L, 1)), lod="off")
        # Start looking at the whole room from a corner, slightly above.
        centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.6])
        extent = max(xmax - xmin, ymax - ymin, 2.0)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + np.array([-0.45, -0.7, 0.55]) * extent)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    # --- GUI --------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        self._gui_playing = gui.add_checkbox("Playing", initial_value=True)
        self._gui_frame = gui.add_slider("Frame", min=0, max=max(self.num_frames - 1, 1), step=1, initial_value=0)
        self._gui_speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
        self._gui_tracked = gui.add_checkbox(
            "Tracked motion", initial_value=False, disabled="tracked" not in self._motions,
            hint="Physics-tracked motion (tracked.npz)" if "tracked" in self._motions
            else "No tracked.npz in this run folder")
        self._gui_paths = gui.add_checkbox("Planned paths", initial_value=True,
                                           disabled=not self._path_handles)
        self._gui_contacts = gui.add_markdown(self._contact_text(np.zeros(4, bool)))

        @self._gui_frame.on_update
        def _(_event) -> None:
            with self._lock:
                if int(self._gui_frame.value) != self.frame:
                    self._frame_f = float(self._gui_frame.value)
            self.show_frame(int(self._gui_frame.value))

        @self._gui_tracked.on_update
        def _(_event) -> None:
            self.show_frame(self.frame)

        @self._gui_paths.on_update
        def _(_event) -> None:
            for h in self._path_handles:
                h.visible = bool(self._gui_paths.value)

    @staticmethod
    def _contact_text(labels: np.ndarray) -> str:
        cells = [f"{name.replace('_', ' ')}: **{'contact' if on else '—'}**"
                 for name, on in zip(CONTACT_NAMES, labels)]
        return "  \n".join(cells)

    # --- frames -----------------------------------------------------------------------------------
    def show_frame(self, t: int) -> None:
        """Pose the body and objects at frame `t` of the selected motion."""
        t = int(np.clip(t, 0, self.num_frames - 1))
        src = self.source
        frames = self._motions[src]
        labels = frames.contacts[t]
        base = np.array(TRACKED_BODY_RGB if src == "tracked" else BODY_RGB, np.uint8)
        L = frames.cyl_pos.shape[1]
        colours = np.tile(base, (L, 1))
        for k, rgb in enumerate((HAND_CONTACT_RGB, HAND_CONTACT_RGB, FOOT_CONTACT_RGB, FOOT_CONTACT_RGB)):
            if labels[k]:
                colours[self._masks[k]] = rgb
        with self._lock, self.server.atomic():
            self._cyl.batched_positions = frames.cyl_pos[t]
            self._cyl.batched_wxyzs = frames.cyl_wxyz[t]
            self._cyl.batched_colors = colours
            self._sph.batched_positions = frames.sph_pos[t]
            self._sph.batched_colors = np.concatenate([colours, colours])
            switched = src != self._shown_source
            self._shown_source = src
            for track in self._tracks[src]:
                if track.moved or switched:
                    h = self._object_handles[track.name]
                    h.position = track.trans[t]
                    h.wxyz = _wxyz(track.rot[t])
            self._gui_contacts.content = self._contact_text(labels)

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(PLAYBACK_TICK_S):
            now = time.monotonic()
            dt, last = now - last, now
            if not self._gui_playing.value or self.num_frames < 2:
                continue
            with self._lock:
                self._frame_f = (self._frame_f + dt * FPS * float(self._gui_speed.value)) % self.num_frames
                t = self.frame
            if t != int(self._gui_frame.value):
                self._gui_frame.value = t  # its on_update poses the body

    # --- lifetime ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop playback and the server."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.server.stop()

    def serve_forever(self) -> None:
        """Block until Ctrl-C, then close."""
        try:
            while not self._stop.is_set():
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()


def build_viewer(run_dir: str | Path | RunDir, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST) -> ViewerApp:
    """Load `run_dir` (a run folder or motion.npz, or a loaded RunDir) and start serving it.

    port 0 picks a free port; a busy port moves to the next free one (see ViewerApp.port).
    """
    import viser

    run = run_dir if isinstance(run_dir, RunDir) else load_run(run_dir)
    try:
        server = viser.ViserServer(host=host, port=port, label="hoigen", verbose=False)
    except (OSError, OverflowError, ValueError) as err:  # an unknown host, a port out of range
        from hoigen.usertext import plain

        raise HoigenError(f"cannot serve the viewer on {plain(host, 60)}:{port} ({plain(err, 80)}); give --host an "
                          "address of this machine (127.0.0.1, 0.0.0.0) and --port a number from 0 to 65535.") from None
    try:
        return ViewerApp(run, server, host)
    except BaseException:
        server.stop()
        raise


def _body_frames(body, motion: Motion) -> _BodyFrames:
    f = capsule_frames(body, motion)
    return _BodyFrames(
        cyl_pos=f.centre.astype(np.float32),
        cyl_wxyz=f.wxyz.astype(np.float32),
        cyl_scale=np.stack([f.radius, f.radius, np.maximum(f.length, 1e-6)], -1).astype(np.float32),
        sph_pos=np.concatenate([f.start, f.end], 1).astype(np.float32),
        sph_scale=np.concatenate([f.radius, f.radius]).astype(np.float32),
        contacts=f.contacts,
    )


def _wxyz(R: np.ndarray) -> np.ndarray:
    return np.asarray(matrix_to_quaternion(np.asarray(R, dtype=float)))

