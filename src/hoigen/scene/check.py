"""Tables for the CLI: `hoigen scene check` (one row per scene object) and `hoigen catalog`."""

from __future__ import annotations

from rich.table import Table

from hoigen.scene.catalog import CATEGORIES
from hoigen.scene.objects import object_geometry, resting_on
from hoigen.scene.schema import Scene
from hoigen.usertext import for_console


def _metres(v: float) -> str:
    return f"{v:.2f}" if abs(v) >= 0.1 or v == 0 else f"{v:.3f}"


def _size(size) -> str:
    return "×".join(_metres(float(s)) for s in size)


def scene_table(scene: Scene) -> Table:
    """One row per object: name, category, size, position, yaw, static, what it stands on, mass."""
    table = Table(title=f"scene {for_console(scene.name)}: {len(scene.objects)} objects", title_justify="left")
    table.add_column("name", style="bold")
    table.add_column("category")
    table.add_column("size w×d×h (m)", justify="right")
    table.add_column("position x, y, z (m)", justify="right")
    table.add_column("yaw (°)", justify="right")
    table.add_column("static", justify="center")
    table.add_column("on")
    table.add_column("mass (kg)", justify="right")
    on = resting_on(scene)
    for obj in scene.objects:
        geo = object_geometry(scene, obj)
        kind = obj.category if geo.source == "catalog" else (
            f"{obj.category} (box)" if geo.source == "box" else f"{obj.category} (mesh)")
        table.add_row(
            for_console(obj.name), for_console(kind), _size(geo.size),
            ", ".join(_metres(c) for c in obj.position), f"{obj.yaw:.0f}",
            "yes" if obj.static else "no", for_console(on[obj.name] or "floor"), f"{geo.mass_kg:.1f}")
    return table


def catalog_table() -> Table:
    """One row per catalog category: id, default size, mass, support height, description."""
    table = Table(title=f"object catalog: {len(CATEGORIES)} categories (front is +y)",
                  title_justify="left")
    table.add_column("id", style="bold")
    table.add_column("default size w×d×h (m)", justify="right")
    table.add_column("mass (kg)", justify="right")
    table.add_column("support top (m)", justify="right")
    table.add_column("description")
    for cat in CATEGORIES.values():
        top = _metres(cat.support_top.height_m) if cat.support_top is not None else "-"
        table.add_row(cat.name, _size(cat.default_size), f"{cat.mass_kg:g}", top, cat.description)
    return table

