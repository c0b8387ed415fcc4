"""Scene files (DESIGN §3 scene.json): typed models, loading, and validation.

Every problem a user can put in a scene file is reported as a `SceneError` whose message is one
sentence naming the file, the entry and the field, and what to do about it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pydantic
from pydantic import (
    BaseModel,
    ConfigDict,
    PrivateAttr,
    Strict,
    StrictBool,
    StrictStr,
    field_validator,
    model_validator,
)
from shapely.geometry import Point, Polygon
from shapely.geometry import box as shapely_box

from hoigen.errors import SceneError
from hoigen.io import jsontext

# --- tolerances (metres, square metres) --------------------------------------------------------
ROOM_TOLERANCE_M = 0.001  # an object may touch the wall within 1 mm
OVERLAP_AREA_TOLERANCE_M2 = 1e-4  # footprints may overlap by 1 cm^2 (touching, rounding)
OVERLAP_HEIGHT_TOLERANCE_M = 0.01  # z-intervals may overlap by 1 cm
STACK_TOLERANCE_M = 0.01  # an object stands on a support when its bottom is within 1 cm of it
HUMAN_CLEARANCE_M = 0.10  # the human's start must be this far from walls and objects
STEP_ON_HEIGHT_M = 0.03  # objects this flat (a yoga mat) can be stood on
FRONT_MAX_TILT = 1e-3  # |front_z| / |front| for a front that counts as horizontal
MAX_ROOM_SIDE_M = 50.0  # a room's extent along x or y (the path planner's grid is sized for this)

Num = Annotated[float, Strict()]  # a JSON number (not a string or bool); finiteness by config

_OBJECT_FIELDS = ("name", "category", "size", "position", "yaw", "static", "mesh", "front", "mass_kg")

# What each field must be, phrased to finish "FIELD must be ...".
_FIELD_HELP: dict[tuple[str, str], str] = {
    ("scene", "name"): "name must be a string",
    ("scene", "room"): "room must be an object with either \"size\": [x, y] or \"polygon\": [[x, y], ...]",
    ("scene", "human"): "human must be an object {\"position\": [x, y], \"yaw\": degrees}",
    ("scene", "objects"): "objects must be a list of object entries",
    ("room", "size"): "size must be two positive numbers [x, y] in metres",
    ("room", "polygon"): "polygon must be a list of at least three [x, y] points in metres",
    ("human", "position"): "position must be two finite numbers [x, y] in metres",
    ("human", "yaw"): "yaw must be a finite number of degrees (0 faces +y, counter-clockwise)",
    ("object", "name"): "name must be a non-empty string",
    ("object", "category"): "category must be a string: a catalog id (run `hoigen catalog`) or "
                            "your own kind together with a size or a mesh",
    ("object", "size"): "size must be three positive numbers [width, depth, height] in metres",
    ("object", "position"): "position must be three finite numbers [x, y, z] in metres",
    ("object", "yaw"): "yaw must be a finite number of degrees (0 faces +y, counter-clockwise)",
    ("object", "static"): "static must be true or false",
    ("object", "mesh"): "mesh must be a file path (OBJ, PLY, STL or GLB) relative to the scene file",
    ("object", "front"): "front must be three numbers [x, y, 0]: a non-zero horizontal direction",
    ("object", "mass_kg"): "mass_kg must be a positive number of kilograms",
}
_SECTION_FIELDS = {
    "scene": ("name", "room", "human", "objects"),
    "room": ("size", "polygon"),
    "human": ("position", "yaw"),
    "object": _OBJECT_FIELDS,
}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class Room(_Model):
    """The floor: `size` [x, y] spans (0, 0)-(x, y); or a `polygon` of [x, y] corners."""

    size: tuple[Num, Num] | None = None
    polygon: list[tuple[Num, Num]] | None = None

    @field_validator("size")
    @classmethod
    def _positive_size(cls, v):
        if v is not None and min(v) <= 0:
            raise ValueError(_FIELD_HELP[("room", "size")])
        if v is not None and max(v) > MAX_ROOM_SIDE_M:
            raise ValueError(f"size must be at most {MAX_ROOM_SIDE_M:g} m along each side (a room, not a site)")
        return v

    @field_validator("polygon")
    @classmethod
    def _simple_polygon(cls, v):
        if v is None:
            return v
        if len(v) < 3:
            raise ValueError(_FIELD_HELP[("room", "polygon")])
        poly = Polygon(v)
        if not poly.is_valid or poly.area <= 0:
            raise ValueError("polygon must be a simple (not self-crossing) outline with positive "
                             "area; list its corners in order around the room")
        x0, y0, x1, y1 = poly.bounds
        if max(x1 - x0, y1 - y0) > MAX_ROOM_SIDE_M:
            raise ValueError(f"polygon must span at most {MAX_ROOM_SIDE_M:g} m along x and y (a room, not a site)")
        return v

    @model_validator(mode="after")
    def _exactly_one(self):
        if (self.size is None) == (self.polygon is None):
            raise ValueError("give exactly one of \"size\": [x, y] or \"polygon\": [[x, y], ...]")
        return self

    def outline(self) -> Polygon:
        """The floor outline as a shapely Polygon (world frame, metres)."""
        if self.size is not None:
            return shapely_box(0.0, 0.0, self.size[0], self.size[1])
        return Polygon(self.polygon)


class HumanStart(_Model):
    """Where the person starts: floor position [x, y] (metres) and heading `yaw` (degrees)."""

    position: tuple[Num, Num]
    yaw: Num = 0.0

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw)


class SceneObject(_Model):
    """One object: catalog `category` (or own kind with `size`/`mesh`) at an upright pose.

    position: [x, y, z] of the bottom-centre of the bbox (z > 0 when stacked); yaw in degrees.
    """

    name: StrictStr
    category: StrictStr
    size: tuple[Num, Num, Num] | None = None
    position: tuple[Num, Num, Num]
    yaw: Num = 0.0
    static: StrictBool = False
    mesh: StrictStr | None = None
    front: tuple[Num, Num, Num] | None = None
    mass_kg: Num | None = None

    @field_validator("name")
    @classmethod
    def _non_empty_name(cls, v):
        if not v.strip():
            raise ValueError(_FIELD_HELP[("object", "name")])
        return v

    @field_validator("category")
    @classmethod
    def _non_empty_category(cls, v):
        if not v.strip():
            raise ValueError(_FIELD_HELP[("object", "category")])
        return v

    @field_validator("size")
    @classmethod
    def _positive_size(cls, v):
        if v is not None and min(v) <= 0:
            raise ValueError(_FIELD_HELP[("object", "size")])
        return v

    @field_validator("position")
    @classmethod
    def _above_floor(cls, v):
        if v[2] < 0:
            raise ValueError(f"position[2] (the object's bottom height) is {v[2]:g} m, below the "
                             "floor; use 0 for the floor or the height of the top it stands on")
        return v

    @field_validator("front")
    @classmethod
    def _horizontal_front(cls, v):
        if v is None:
            return v
        norm = math.sqrt(sum(c * c for c in v))
        if norm < 1e-9 or abs(v[2]) > FRONT_MAX_TILT * norm:
            raise ValueError(_FIELD_HELP[("object", "front")])
        return v

    @field_validator("mass_kg")
    @classmethod
    def _positive_mass(cls, v):
        if v is not None and v <= 0:
            raise ValueError(_FIELD_HELP[("object", "mass_kg")])
        return v

    @field_validator("mesh")
    @classmethod
    def _non_empty_mesh(cls, v):
        if v is not None and not v.strip():
            raise ValueError(_FIELD_HELP[("object", "mesh")])
        return v

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw)

    @property
    def position_xy(self) -> np.ndarray:
        return np.array(self.position[:2], dtype=float)


class Scene(_Model):
    """A whole scene file. `source_dir` is the folder of the file (for relative mesh paths)."""

    name: StrictStr
    room: Room
    human: HumanStart
    objects: list[SceneObject] = []

    _source_dir: Path | None = PrivateAttr(default=None)
    _label: str = PrivateAttr(default="scene")
    _geometry_cache: dict = PrivateAttr(default_factory=dict)

    @property
    def source_dir(self) -> Path | None:
        """Folder that relative `mesh` paths are resolved against (None: current directory)."""
        return self._source_dir

    @property
    def label(self) -> str:
        """How messages name this scene: its file path, or its name when it did not come from a file."""
        return self._label

    @property
    def object_names(self) -> list[str]:
        return [o.name for o in self.objects]

    def object(self, name: str) -> SceneObject:
        """The object called `name`; SceneError naming the known objects if there is none."""
        for obj in self.objects:
            if obj.name == name:
                return obj
        known = ", ".join(self.object_names) or "none"
        raise SceneError(f"scene {self._label} has no object named {name!r}; its objects are "
                         f"{known}.")

    def index(self, name: str) -> int:
        """Position of the object called `name` in `objects`."""
        return self.object_names.index(self.object(name).name)

    def resolve_mesh_path(self, obj: SceneObject) -> Path | None:
        if obj.mesh is None:
            return None
        path = Path(obj.mesh).expanduser()
        if not path.is_absolute() and self._source_dir is not None:
            path = self._source_dir / path
        return path

    def digest(self) -> str:
        """sha256 of what the scene says (room, human, objects; mesh paths resolved), so that a
        copy of the file with other formatting or absolute mesh paths has the same digest."""
        data = self.model_dump(mode="json")
        for entry, obj in zip(data["objects"], self.objects):
            if obj.mesh is not None:
                entry["mesh"] = str(self.resolve_mesh_path(obj).resolve())
        text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(text.encode("ascii")).hexdigest()


# --- loading ------------------------------------------------------------------------------------


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and fully validate a scene file (schema, categories, meshes, geometry)."""
    path = Path(path)
    label = str(path)
    if not path.is_file():
        raise SceneError(f"scene file {label} not found; check the path.")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a BOM (Windows editors) is fine
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"scene file {label} could not be read ({err}); save it as UTF-8 text.") from err
    try:
        data = jsontext.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError(f"scene {label} is not valid JSON: {err.msg} at line {err.lineno}, "
                         f"column {err.colno}; fix the syntax there.") from None
    return parse_scene(data, source_dir=path.resolve().parent, label=label)


def parse_scene(data: Any, source_dir: str | os.PathLike | None = None, label: str | None = None,
                check_geometry: bool = True) -> Scene:
    """Validate a scene given as a dict (the parsed JSON); `label` names it in messages.

    A missing top-level `name` defaults to the file's stem.
    """
    label = label or (data.get("name") if isinstance(data, dict) and isinstance(data.get("name"), str)
                      else "scene")
    if not isinstance(data, dict):
        raise SceneError(f"scene {label} must be a JSON object with \"name\", \"room\", \"human\" "
                         "and \"objects\".")
    if "name" not in data:
        data = {"name": Path(label).stem, **data}
    try:
        scene = Scene.model_validate(data)
    except pydantic.ValidationError as err:
        raise SceneError(_explain(err, data, label)) from None
    scene._source_dir = Path(source_dir) if source_dir is not None else None
    scene._label = label
    _check_entries(scene)
    if check_geometry:
        validate_scene_geometry(scene)
    return scene


def _where_object(scene_or_data, index: int) -> str:
    objects = scene_or_data.objects if isinstance(scene_or_data, Scene) else scene_or_data.get("objects")
    name = None
    if isinstance(objects, list) and index < len(objects):
        entry = objects[index]
        name = entry.name if isinstance(entry, SceneObject) else (
            entry.get("name") if isinstance(entry, dict) else None)
    return f"objects[{index}]" + (f" ({name!r})" if isinstance(name, str) and name else "")


def _explain(err: pydantic.ValidationError, data: dict, label: str) -> str:
    """Turn pydantic's first error into one sentence naming the file, entry and field."""
    e = err.errors(include_url=False)[0]
    loc = list(e["loc"])
    section, where = "scene", ""
    if loc and loc[0] == "objects" and len(loc) >= 2 and isinstance(loc[1], int):
        section, where, loc = "object", _where_object(data, loc[1]), loc[2:]
    elif loc and loc[0] in ("room", "human") and isinstance(data.get(loc[0]), dict):
        section, where, loc = loc[0], loc[0], loc[1:]
    prefix = f"scene {label}: " + (f"{where}: " if where else "")
    field = loc[0] if loc and isinstance(loc[0], str) else None
    kind = e["type"]
    allowed = ", ".join(_SECTION_FIELDS[section])

    if kind == "extra_forbidden" and field is not None:
        return f"{prefix}unknown field {field!r}; the allowed fields are {allowed}."
    if kind == "missing" and field is not None and len(loc) == 1:
        return f"{prefix}missing field {field!r}; add it ({_FIELD_HELP[(section, field)]})."
    if field is None:  # the entry itself is wrong, or a whole-entry rule failed
        if kind == "value_error":
            return f"{prefix}{_value_error_text(e)}."
        what = {"object": "each object must be a JSON object with " + allowed,
                "room": _FIELD_HELP[("scene", "room")], "human": _FIELD_HELP[("scene", "human")],
                "scene": "the scene must be a JSON object with " + allowed}[section]
        return f"{prefix}{what}."
    if kind == "value_error":
        return f"{prefix}{_value_error_text(e)}."
    help_text = _FIELD_HELP.get((section, field), f"{field} is invalid ({e['msg']})")
    got = e.get("input")
    shown = "" if isinstance(got, (dict, list)) or got is None else f" (got {got!r})"
    return f"{prefix}{help_text}{shown}."


def _value_error_text(e: dict) -> str:
    ctx = e.get("ctx") or {}
    text = str(ctx.get("error", e["msg"]))
    return text.rstrip(".")


def _check_entries(scene: Scene) -> None:
    """Rules that involve more than one field: unique names, known categories, mesh files."""
    from hoigen.scene.catalog import CATEGORIES, closest_category

    seen: dict[str, int] = {}
    for i, obj in enumerate(scene.objects):
        where = f"scene {scene.label}: {_where_object(scene, i)}"
        if obj.name in seen:
            raise SceneError(f"{where}: the name {obj.name!r} is already used by objects"
                             f"[{seen[obj.name]}]; give every object its own name.")
        seen[obj.name] = i
        if obj.category not in CATEGORIES and obj.size is None and obj.mesh is None:
            hint = closest_category(obj.category)
            did_you_mean = f" (did you mean {hint!r}?)" if hint else ""
            raise SceneError(f"{where}: unknown category {obj.category!r}{did_you_mean}; use a "
                             "catalog id (run `hoigen catalog`), or give a \"size\" for a plain "
                             "box or a \"mesh\" file.")
        if obj.mesh is not None:
            path = scene.resolve_mesh_path(obj)
            if not path.is_file():
                raise SceneError(f"{where}: mesh file {obj.mesh!r} not found (looked for "
                                 f"{path}); fix the path, which is relative to the scene file.")


# --- geometry checks ----------------------------------------------------------------------------


def validate_scene_geometry(scene: Scene) -> None:
    """Raise SceneError if an object leaves the room, objects interpenetrate, an object floats,
    or the human starts outside the room or inside an object. Stacking on a support is fine."""
    from hoigen.scene.objects import object_geometry, resting_on

    room = scene.room.outline()
    room_ok = room.buffer(ROOM_TOLERANCE_M)
    geos = [object_geometry(scene, obj) for obj in scene.objects]
    prints = [g.footprint(obj.position, obj.yaw_rad) for g, obj in zip(geos, scene.objects)]
    xmin, ymin, xmax, ymax = room.bounds
    for i, (obj, fp) in enumerate(zip(scene.objects, prints)):
        if not room_ok.contains(fp):
            out = max(room.exterior.distance(Point(c)) for c in fp.exterior.coords
                      if not room.contains(Point(c)))
            raise SceneError(
                f"scene {scene.label}: {_where_object(scene, i)} at ({obj.position[0]:g}, "
                f"{obj.position[1]:g}) sticks out of the room by {out:.2f} m; move it inside "
                f"(the room spans x {xmin:g} to {xmax:g} m, y {ymin:g} to {ymax:g} m).")

    resting_on(scene)  # raises SceneError for an object that floats
    for i in range(len(scene.objects)):
        a, ga = scene.objects[i], geos[i]
        for j in range(i + 1, len(scene.objects)):
            b, gb = scene.objects[j], geos[j]
            if prints[i].intersection(prints[j]).area <= OVERLAP_AREA_TOLERANCE_M2:
                continue
            lo = max(a.position[2], b.position[2])
            hi = min(a.position[2] + ga.size[2], b.position[2] + gb.size[2])
            if hi - lo <= OVERLAP_HEIGHT_TOLERANCE_M:
                continue
            # Compare only the parts of each object inside the shared height band, so that a box
            # under a table or a cushion on a chair seat is not an overlap.
            band = (lo + OVERLAP_HEIGHT_TOLERANCE_M / 2, hi - OVERLAP_HEIGHT_TOLERANCE_M / 2)
            pa = ga.footprint(a.position, a.yaw_rad, z_range=band)
            pb = gb.footprint(b.position, b.yaw_rad, z_range=band)
            if pa.is_empty or pb.is_empty:
                continue
            area = pa.intersection(pb).area
            if area <= OVERLAP_AREA_TOLERANCE_M2:
                continue
            upper, lower = (j, i) if b.position[2] >= a.position[2] else (i, j)
            lower_geo = geos[lower]
            if lower_geo.support is not None:
                z_top = scene.objects[lower].position[2] + lower_geo.support.z_m
                hint = (f"move one of them apart, or set {scene.objects[upper].name!r} "
                        f"position[2] to {z_top:.3g} to stand it on {scene.objects[lower].name!r}")
            else:
                hint = "move one of them apart"
            raise SceneError(
                f"scene {scene.label}: {_where_object(scene, i)} and {_where_object(scene, j)} "
                f"interpenetrate at the start ({area * 1e4:.0f} cm² of floor over "
                f"{(hi - lo) * 100:.0f} cm of height); {hint}.")

    hx, hy = scene.human.position
    person = Point(hx, hy)
    if not room.buffer(-HUMAN_CLEARANCE_M).contains(person):
        raise SceneError(
            f"scene {scene.label}: human: start position ({hx:g}, {hy:g}) is outside the room or "
            f"within {HUMAN_CLEARANCE_M:g} m of a wall; move it onto free floor inside the room "
            f"(x {xmin:g} to {xmax:g} m, y {ymin:g} to {ymax:g} m).")
    disc = person.buffer(HUMAN_CLEARANCE_M)
    for i, (obj, g, fp) in enumerate(zip(scene.objects, geos, prints)):
        if obj.position[2] + g.size[2] <= STEP_ON_HEIGHT_M:
            continue  # a mat: the person may stand on it
        if fp.intersects(disc) and fp.intersection(disc).area > OVERLAP_AREA_TOLERANCE_M2:
            raise SceneError(
                f"scene {scene.label}: human: start position ({hx:g}, {hy:g}) is inside "
                f"{_where_object(scene, i)} (or within {HUMAN_CLEARANCE_M:g} m of it); move the "
                "human to free floor.")
