"""A compact text description of a scene for LLM prompts: room, human start, and every object
with its size, pose, static flag, top surface and what it stands on.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hoigen.scene import Scene


def _fmt(values, digits: int = 2) -> str:
    return "(" + ", ".join(f"{float(v):.{digits}f}" for v in values) + ")"


def describe_scene(scene: Scene) -> str:
    """The scene as a few lines of text, with every number an LLM needs to reason about a layout."""
    from hoigen.scene.objects import object_geometry, resting_on

    lines = []
    room = scene.room
    polygon = getattr(room, "polygon", None)
    if polygon:
        xs = [p[0] for p in polygon]
        ys = [p[1] for p in polygon]
        corners = ", ".join(_fmt(p) for p in polygon)
        lines.append(
            f"Room: polygon with corners {corners} (x {min(xs):.2f}–{max(xs):.2f} m, "
            f"y {min(ys):.2f}–{max(ys):.2f} m)."
        )
    else:
        sx, sy = room.size
        lines.append(
            f"Room: {float(sx):.2f} m east-west (x from 0 to {float(sx):.2f}) by {float(sy):.2f} m "
            f"north-south (y from 0 to {float(sy):.2f})."
        )
    lines.append(
        "Axes: +x is east, +y is north, z is up, floor at z = 0. Yaw is in degrees, counter-"
        "clockwise seen from above; yaw 0 faces north (+y), 90 west, 180 south, 270 (-90) east. "
        "An object's front is the way its yaw faces."
    )
    human = scene.human
    lines.append(f"Human starts at {_fmt(human.position[:2])} facing yaw {float(human.yaw):.0f}.")
    lines.append(
        "Objects (position = centre of the bottom face; size = width x depth x height in metres):"
    )
    under = resting_on(scene)
    for obj in scene.objects:
        geometry = object_geometry(scene, obj)
        size = "x".join(f"{float(v):.2f}" for v in geometry.size)
        position = list(obj.position) + [0.0] * (3 - len(obj.position))
        parts = [
            f"- {obj.name}: category {geometry.category}",
            f"size {size}",
            f"position {_fmt(position)}",
            f"yaw {float(obj.yaw):.0f}",
            "static (cannot move)" if geometry.static else "movable",
        ]
        if geometry.support is not None:
            top = position[2] + float(geometry.support.z_m)
            parts.append(f"top surface at {top:.2f} m")
        support = under[obj.name]
        parts.append("on the floor" if support is None else f"stands on {support}")
        lines.append(", ".join(parts) + ".")
    return "\n".join(lines)
