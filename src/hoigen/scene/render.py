"""Top-down pictures of a scene: room, object footprints, fronts, support tops, the human.

`draw_scene` writes a PNG. The pieces (`new_figure`, `draw_layout`, `draw_human`, `draw_path`,
`save_figure`) are public so that the planner can draw start and target layouts and paths on
the same axes (e.g. `draw_layout(ax, scene, poses=targets, alpha=0.4)`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.patches import Polygon as PolygonPatch
from matplotlib.ticker import MultipleLocator
from shapely.geometry import MultiPolygon, Polygon

from hoigen.conventions import facing_vector
from hoigen.io.atomic import atomic_path, check_writable
from hoigen.scene.objects import object_geometry
from hoigen.scene.schema import Scene

FIGURE_SIZE_IN = (10.0, 8.0)
DPI = 100
IMAGE_SIZE_PX = (int(FIGURE_SIZE_IN[0] * DPI), int(FIGURE_SIZE_IN[1] * DPI))  # (width, height)
HUMAN_RADIUS_M = 0.2  # drawn size of the person
_MARGIN_M = 0.3
_STATIC_FACE = "#c8c8c8"
_STATIC_EDGE = "#606060"
_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#bcbd22", "#17becf", "#7f7f7f")
_LABEL_MIN_GAP_M = 0.22
_LABEL_ZORDER = 70  # above every footprint, below the human and paths

Pose = tuple[float, float, float, float]  # x, y, z (metres), yaw (degrees)


def object_color(scene: Scene, name: str) -> str:
    """The colour an object gets in every picture of this scene (by its place in the file)."""
    return _PALETTE[scene.index(name) % len(_PALETTE)]


def new_figure(scene: Scene, title: str | None = None) -> tuple[Figure, Axes]:
    """A figure of IMAGE_SIZE_PX with metre grid, equal aspect and the room outline drawn."""
    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.07, right=0.76, bottom=0.08, top=0.93)
    ax = fig.add_subplot(1, 1, 1)
    room = scene.room.outline()
    xmin, ymin, xmax, ymax = room.bounds
    ax.set_xlim(xmin - _MARGIN_M, xmax + _MARGIN_M)
    ax.set_ylim(ymin - _MARGIN_M, ymax + _MARGIN_M)
    ax.set_aspect("equal", adjustable="box")
    ax.xaxis.set_major_locator(MultipleLocator(1.0))
    ax.yaxis.set_major_locator(MultipleLocator(1.0))
    ax.xaxis.set_minor_locator(MultipleLocator(0.5))
    ax.yaxis.set_minor_locator(MultipleLocator(0.5))
    ax.grid(which="major", color="#b0b0b0", linewidth=0.6, alpha=0.7, zorder=0)
    ax.grid(which="minor", color="#d8d8d8", linewidth=0.4, alpha=0.6, zorder=0)
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    ax.set_title(title if title is not None else f"scene {scene.name}")
    ax.add_patch(PolygonPatch(np.asarray(room.exterior.coords), closed=True, facecolor="#fbfaf5",
                              edgecolor="black", linewidth=2.0, zorder=1))
    return fig, ax


def _polygons(geom) -> list[Polygon]:
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [geom] if isinstance(geom, Polygon) and not geom.is_empty else []


def _pose_of(scene: Scene, name: str, poses: dict | None) -> Pose:
    if poses and name in poses:
        x, y, z, yaw = poses[name]
        return float(x), float(y), float(z), float(yaw)
    obj = scene.object(name)
    return (*obj.position, obj.yaw)


def draw_layout(ax: Axes, scene: Scene, poses: dict[str, Pose] | None = None, alpha: float = 1.0,
                labels: bool = True, fronts: bool = True, supports: bool = True,
                only: list[str] | None = None, linestyle: str = "-") -> None:
    """Draw object footprints on `ax`, at the scene's poses or `poses` {name: (x, y, z, yaw_deg)}.

    Static objects are grey and hatched, movable ones coloured (object_color); stacked objects
    are drawn above what they stand on; support tops are dashed; arrows show each front.
    only: draw just these objects. alpha < 1 and a dashed linestyle suit a target layout drawn
    over the start.
    """
    names = only if only is not None else scene.object_names
    order = sorted(names, key=lambda n: _pose_of(scene, n, poses)[2])  # bottom first
    placed: list[np.ndarray] = []
    pending: list[tuple[str, np.ndarray, float]] = []
    for rank, name in enumerate(order):
        obj = scene.object(name)
        geo = object_geometry(scene, obj)
        x, y, z, yaw_deg = _pose_of(scene, name, poses)
        yaw = math.radians(yaw_deg)
        base_z = 2 + 3 * rank
        if obj.static:
            face, edge, hatch = _STATIC_FACE, _STATIC_EDGE, "///"
        else:
            face, edge, hatch = object_color(scene, name), object_color(scene, name), None
        fill_alpha = (0.55 if not obj.static else 0.9) * alpha
        for poly in _polygons(geo.footprint((x, y, z), yaw)):
            ax.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True,
                                      facecolor=face, edgecolor="none", alpha=fill_alpha,
                                      hatch=hatch, zorder=base_z))
            ax.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True, fill=False,
                                      edgecolor=edge, linewidth=1.4, linestyle=linestyle,
                                      alpha=alpha, zorder=base_z + 0.1))
        if supports:
            top = geo.world_support((x, y, z), yaw)
            if top is not None:
                for poly in _polygons(top[1]):
                    ax.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True,
                                              fill=False, edgecolor="black", linewidth=0.8,
                                              linestyle=(0, (4, 3)), alpha=0.7 * alpha,
                                              zorder=base_z + 0.2))
        if fronts:
            length = float(np.clip(0.6 * max(geo.size[0], geo.size[1]), 0.15, 0.45))
            dx, dy = facing_vector(yaw) * length
            ax.annotate("", xy=(x + dx, y + dy), xytext=(x, y), zorder=base_z + 0.3,
                        arrowprops=dict(arrowstyle="-|>", color="black", lw=1.2, alpha=alpha,
                                        shrinkA=0, shrinkB=0))
        if labels:
            pending.append((name, np.array([x, y]), _LABEL_ZORDER))
    # Labels of the topmost objects go exactly on them; lower ones step aside.
    for name, spot, z in reversed(pending):
        while any(np.linalg.norm(spot - p) < _LABEL_MIN_GAP_M for p in placed):
            spot = spot + np.array([0.0, -_LABEL_MIN_GAP_M])
        placed.append(spot)
        ax.text(spot[0], spot[1], name, fontsize=8, ha="center", va="center", zorder=z,
                alpha=max(alpha, 0.6),
                bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none",
                          alpha=0.75 * max(alpha, 0.6)))


def draw_human(ax: Axes, position, yaw_deg: float, color: str = "#d62728", label: str | None = None,
               alpha: float = 1.0) -> None:
    """The person as a circle at `position` (2,) with an arrow along its heading."""
    x, y = float(position[0]), float(position[1])
    ax.add_patch(Circle((x, y), HUMAN_RADIUS_M, facecolor=color, edgecolor=color, alpha=0.35 * alpha,
                        zorder=90))
    ax.add_patch(Circle((x, y), HUMAN_RADIUS_M, fill=False, edgecolor=color, linewidth=1.5,
                        alpha=alpha, zorder=90.1))
    dx, dy = facing_vector(math.radians(yaw_deg)) * (HUMAN_RADIUS_M * 2.2)
    ax.annotate("", xy=(x + dx, y + dy), xytext=(x, y), zorder=90.2,
                arrowprops=dict(arrowstyle="-|>", color=color, lw=2.0, alpha=alpha,
                                shrinkA=0, shrinkB=0))
    if label:
        ax.text(x, y - HUMAN_RADIUS_M - 0.12, label, fontsize=8, ha="center", va="top",
                color=color, zorder=90.3)


def draw_path(ax: Axes, points, color: str = "black", label: str | None = None,
              linestyle: str = "-", alpha: float = 1.0) -> None:
    """A 2D path (N, 2) metres, with dots at its waypoints and an arrow at its end."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return
    ax.plot(pts[:, 0], pts[:, 1], color=color, linestyle=linestyle, linewidth=1.6, alpha=alpha,
            marker="o", markersize=3, label=label, zorder=80)
    if len(pts) >= 2:
        ax.annotate("", xy=pts[-1], xytext=pts[-2], zorder=80.1,
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.6, alpha=alpha,
                                    shrinkA=0, shrinkB=0))


def legend_handles(extra: list | None = None) -> list:
    """Legend entries for what draw_layout and draw_human draw (plus any `extra` handles)."""
    handles = [
        Patch(facecolor=_PALETTE[0], alpha=0.55, edgecolor=_PALETTE[0], label="movable object"),
        Patch(facecolor=_STATIC_FACE, hatch="///", edgecolor=_STATIC_EDGE, label="static object"),
        Line2D([], [], color="black", linestyle=(0, (4, 3)), linewidth=0.8, label="support top"),
        Line2D([], [], color="black", marker=">", markersize=6, linewidth=1.2, label="front"),
        Line2D([], [], color="#d62728", marker="o", markersize=10, linestyle="none",
               markerfacecolor="#f2b1b1", label="human start"),
    ]
    return handles + list(extra or [])


def save_figure(fig: Figure, path: str | os.PathLike, force: bool = False) -> Path:
    """Atomically write `fig` as a PNG of IMAGE_SIZE_PX; refuses to overwrite without force."""
    with atomic_path(path, force) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return Path(path)


def draw_scene(scene: Scene, path: str | os.PathLike, force: bool = False, title: str | None = None,
               extra: Callable[[Axes], list | None] | None = None) -> Path:
    """Write a top-down PNG of `scene` to `path` (IMAGE_SIZE_PX pixels); returns the path.

    extra: called with the axes after the layout and human are drawn, to add more (paths,
    target poses); it may return legend handles to add. Raises OutputExistsError if `path`
    exists and `force` is False.
    """
    check_writable(path, force)  # fail before drawing
    fig, ax = new_figure(scene, title)
    draw_layout(ax, scene)
    draw_human(ax, scene.human.position, scene.human.yaw)
    more = list(extra(ax) or []) if extra is not None else []
    labelled, _ = ax.get_legend_handles_labels()  # e.g. draw_path(..., label="carry path")
    ax.legend(handles=legend_handles(more + labelled), loc="upper left",
              bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return save_figure(fig, path, force)
