"""The `synthesize` stage: plan.json + scene → motion.npz (DESIGN §3).

Generators sit behind one interface (`Generator`) and a registry that `--generator` selects
(`make_generator`). The step loop lives here, outside any generator: for every plan step it
asks the generator for the grasp choice, the navigation to the object and the interaction with
it, joins the pieces, writes the segments (navigation / interaction, contact phases per hand)
and carries each object's pose from step to step, so that objects a step does not move stay
exactly where the last step left them.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hoigen import __version__
from hoigen.clip import Clip, concat, scene_object_tracks
from hoigen.conventions import MOTION_FILE, PLAN_FILE, SCENE_FILE
from hoigen.errors import (
    HoigenError,
    NoGraspError,
    PlanError,
    SceneError,
    SynthesisError,
)
from hoigen.io.atomic import check_writable
from hoigen.io.plan import Plan, PlanStep, check_plan_in_scene, load_plan
from hoigen.registry import Registry
from hoigen.segments import interaction_segment, navigation_segment

if TYPE_CHECKING:
    from hoigen.body.skeleton import BodyModel
    from hoigen.io.motion import Motion
    from hoigen.scene import ObjectGeometry, Scene

# Objects flatter than this (a yoga mat) can be stood on; they are not in the way.
STEP_ON_HEIGHT_M = 0.05


# --- the generator interface -------------------------------------------------------------------


@dataclass
class StepTask:
    """One plan step as a generator sees it: the object (its geometry), its pose now and its
    goal (bottom-centre (3,) metres, scene yaw radians), the planned paths ((N, 2) metres or
    None), `keep_out` (shapely, world: the footprints of every other object where it stands
    now, which the body must not stand in), the room's floor polygon, and `others`: every other
    object that is in the way (not flat enough to step on) as (ObjectGeometry, position (3,),
    yaw) where it stands now, for generators that keep the body out of the furniture in 3D."""

    index: int
    object: str
    action: str
    geometry: ObjectGeometry
    start_t: np.ndarray
    start_yaw: float
    goal_t: np.ndarray
    goal_yaw: float
    approach_path: np.ndarray | None
    carry_path: np.ndarray | None
    keep_out: Any
    room: Any
    others: tuple = ()


class InteractionMotion(Protocol):
    """What `Generator.interact` returns: the clip (starting at the navigation's last frame),
    per grasping hand its contact frames [first, end) in that clip, and the grasp's style."""

    clip: Clip

    @property
    def contact(self) -> dict[str, tuple[int, int]]: ...

    @property
    def grasp_style(self) -> str: ...


class Generator(Protocol):
    """A low-level motion generator for one scene, body and seed. The step loop calls, per step,
    `approach` (the grasp choice), `navigate` (walk from the state's last frame to where the
    interaction begins) and `interact` (the interaction, from the navigation's last frame);
    each returned clip starts exactly at the frame it was given."""

    name: str

    def start(self) -> Clip:
        """The first frame: the person at the scene's human start."""
        ...

    def approach(self, state: Clip, task: StepTask) -> Any: ...

    def navigate(self, state: Clip, task: StepTask, approach: Any) -> Clip: ...

    def interact(self, state: Clip, task: StepTask, approach: Any) -> InteractionMotion: ...

    def meta(self) -> dict:
        """What the motion's meta records about the generator (checkpoints, providers)."""
        ...


# name -> factory(scene, body, seed) -> Generator
GENERATOR_REGISTRY: Registry[Generator] = Registry(
    "generator", {"procedural": "hoigen.procedural.generator:ProceduralGenerator",
                  "diffusion": "hoigen.interaction.generator:DiffusionGenerator"})
GENERATORS = GENERATOR_REGISTRY.factories
register_generator = GENERATOR_REGISTRY.register
generator_names = GENERATOR_REGISTRY.names


def check_generator(name: str, options: dict | None = None):
    """The factory of generator `name`, after checking that it takes `options` (and, where the
    factory has a `check_options`, their values): HoigenError in one sentence otherwise."""
    import inspect

    factory = GENERATOR_REGISTRY.factory(name)
    options = options or {}
    params = inspect.signature(factory).parameters
    unknown = [k for k in options if k not in params]
    if unknown:
        raise HoigenError(f"the {name} generator has no option {', '.join(unknown)}; leave it out or choose a "
                          "generator that takes it.")
    check = getattr(factory, "check_options", None)
    if check is not None:
        check(**options)
    return factory


def make_generator(name: str, scene: Scene, body: BodyModel, seed: int = 0, **options) -> Generator:
    """The generator registered as `name` for this scene, body and seed, with its own keyword
    options (the diffusion generator's `stages`); HoigenError naming the available ones otherwise,
    or naming an option the generator does not take."""
    return check_generator(name, options)(scene, body, seed, **options)


# --- the step loop -----------------------------------------------------------------------------


def _furniture(scene: Scene, poses: dict, exclude: str):
    """Union (shapely, world) of the floor footprints of every object but `exclude` at its
    current pose: where the person cannot stand."""
    import shapely

    from hoigen.scene import object_geometry

    parts = []
    for o in scene.objects:
        if o.name == exclude:
            continue
        geom = object_geometry(scene, o.name)
        if geom.height < STEP_ON_HEIGHT_M:
            continue
        t, yaw = poses[o.name]
        parts.append(geom.footprint(t, yaw))
    return shapely.union_all(parts) if parts else None


def _others(scene: Scene, poses: dict, exclude: str) -> tuple:
    """(ObjectGeometry, position (3,), yaw) of every object but `exclude` that is in the way."""
    from hoigen.scene import object_geometry

    out = []
    for o in scene.objects:
        geom = object_geometry(scene, o.name)
        if o.name != exclude and geom.height >= STEP_ON_HEIGHT_M:
            t, yaw = poses[o.name]
            out.append((geom, np.asarray(t, float), float(yaw)))
    return tuple(out)


def _task(scene: Scene, step: PlanStep, k: int, poses: dict, room) -> StepTask:
    from hoigen.scene import object_geometry

    where = f"plan step {k}"
    name = step.object
    if name not in poses:
        raise PlanError(f"{where} moves {name!r}, which is not in the scene {scene.label}; plan in the "
                        "same scene.")
    geom = object_geometry(scene, name)
    if geom.static:
        raise PlanError(f"{where} moves {name!r}, which the scene marks static; re-plan without it.")
    cur_t, cur_yaw = poses[name]
    return StepTask(k, name, step.action, geom, cur_t, cur_yaw, step.goal.t, step.goal.yaw_rad,
                    step.path("approach"), step.path("carry"), _furniture(scene, poses, exclude=name), room,
                    _others(scene, poses, exclude=name))


def generate(plan: Plan, scene: Scene, body: BodyModel, seed: int = 0,
             generator: str = "procedural", options: dict | None = None) -> tuple[Motion, dict]:
    """(Motion, stage timings) of a plan in a loaded Scene with the named generator.

    Segments (motion.npz `segments`): per step a navigation segment and an interaction segment
    (frames [start, end), tiling the motion), the interaction with its action text, grasp style,
    contact phases per hand and the named phases of its clip."""
    from hoigen.io.motion import motion_from_params

    gen = make_generator(generator, scene, body, seed, **(options or {}))
    poses = {o.name: (np.asarray(o.position, float), o.yaw_rad) for o in scene.objects}
    room = scene.room.outline()
    parts: list[Clip] = [gen.start()]
    segments, timings = [], {"steps_s": []}
    length = 1  # frames of the motion so far
    for k, step in enumerate(plan.steps):
        task = _task(scene, step, k, poses, room)
        t_step = time.perf_counter()
        try:
            approach = gen.approach(parts[-1], task)
            nav = gen.navigate(parts[-1], task, approach)
            inter = gen.interact(nav, task, approach)
        except NoGraspError as err:
            raise SynthesisError(f"plan step {k}: the {task.object} cannot be picked up ({err}); move it "
                                 "with another plan or give it a shape that hands can hold.") from None
        timings["steps_s"].append(round(time.perf_counter() - t_step, 3))
        # Each clip starts at the previous one's last frame, which concat drops.
        shared = length - 1 + nav.num_frames - 1  # the frame where the navigation hands over
        end = shared + inter.clip.num_frames
        segments.append(navigation_segment(length if k else 0, shared + 1, task.object, step=k))
        contact = {s: (shared + g, shared + r) for s, (g, r) in inter.contact.items()}
        # Frame 0 of the clip is the navigation's; its phases start on the next frame.
        phases = [{"name": p["name"], "frames": [shared + max(p["start"], 1), shared + max(p["end"], 1)]}
                  for p in inter.clip.phases]
        segments.append(interaction_segment(shared + 1, end, task.object, task.action, inter.grasp_style, contact,
                                            phases, step=k))
        parts += [nav, inter.clip]
        length = end
        poses[task.object] = (task.goal_t, task.goal_yaw)
    clip = concat(parts)
    obj_t, obj_R = scene_object_tracks(clip, scene.objects)
    meta = {"body": {"name": body.name, "proportions": dict(body.proportions)}, **gen.meta()}
    motion = motion_from_params(body, clip.trans, clip.root_orient, clip.pose_body, clip.pose_hand, clip.contacts,
                                scene.object_names, obj_t, obj_R, segments=segments, meta=meta)
    return motion, timings


# --- the stage ---------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def find_scene_file(plan_dir: Path, scene_path=None) -> Path:
    """The scene of a plan folder: `scene_path` if given, else PLAN_DIR/scene.json."""
    path = Path(scene_path) if scene_path is not None else plan_dir / SCENE_FILE
    if not path.is_file():
        raise SceneError(f"no scene file {path}; copy the scene the plan was made in there as "
                         f"{SCENE_FILE} or pass --scene.")
    return path


def synthesize(plan_dir: str | os.PathLike, generator: str = "procedural", out: str | os.PathLike | None = None,
               seed: int = 0, force: bool = False, *, scene_path: str | os.PathLike | None = None,
               body=None, options: dict | None = None) -> Path:
    """Turn PLAN_DIR/plan.json (and the scene beside it) into a motion file; returns its path.

    out: motion file (default PLAN_DIR/motion.npz); an existing file is only replaced with
    `force`. seed: varies walking style and speeds. scene_path: the scene (default
    PLAN_DIR/scene.json). body: a BodyModel (default: SMPL-X when HOIGEN_SMPLX_DIR is set, else
    the default body; body.smplx_body.load_body). options: the generator's own keyword options
    (make_generator), recorded in the motion's meta.
    """
    plan_dir = Path(plan_dir)
    if plan_dir.is_file():
        plan_path, plan_dir = plan_dir, plan_dir.parent
    else:
        plan_path = plan_dir / PLAN_FILE
    out = Path(out) if out is not None else plan_dir / MOTION_FILE
    check_writable(out, force, suffixes=(".npz",))
    check_generator(generator, options)  # an unknown name or option fails before anything is read
    t0 = time.perf_counter()
    plan = load_plan(plan_path)
    scene_file = find_scene_file(plan_dir, scene_path)
    from hoigen.scene import load_scene

    scene = load_scene(scene_file)
    check_plan_in_scene(plan, scene, label=f"plan {plan_path}")
    if body is None:
        from hoigen.body.smplx_body import load_body

        body = load_body()
    motion, timings = generate(plan, scene, body, seed=seed, generator=generator, options=options)
    timings["total_s"] = round(time.perf_counter() - t0, 3)
    try:
        scene_ref = os.path.relpath(scene_file.resolve(), out.resolve().parent)
    except ValueError:  # another drive
        scene_ref = str(scene_file.resolve())
    motion.meta.update({
        "generator": generator,
        "seed": int(seed),
        "hoigen_version": __version__,
        "planner": plan.llm.model_dump(exclude_none=False),
        "instruction": plan.instruction,
        "timings": timings,
        "input_hashes": {PLAN_FILE: _sha256(plan_path), SCENE_FILE: _sha256(scene_file)},
        "scene_path": scene_ref,
    })
    from hoigen.io.motion import save_motion

    return save_motion(out, motion, force=force)
