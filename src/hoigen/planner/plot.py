"""plan.png: one top-down overlay of a plan — moved objects at their start (faded, dashed) and
every object at its target (solid), approach paths dashed, carry paths solid, step numbers, the
human's start. Built on the scene's drawing helpers (hoigen.scene.render).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hoigen.planner.pipeline import PlanResult

_STEP_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22")
_START_ALPHA = 0.3


def _render_poses(poses) -> dict[str, tuple[float, float, float, float]]:
    return {n: (*p.position, p.yaw_deg()) for n, p in poses.items()}


def draw_plan(result: PlanResult, path: str | Path) -> Path:
    """Draw the plan of `result` to the PNG `path` (written directly; the caller makes it atomic)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from hoigen.scene.render import (
        DPI,
        draw_human,
        draw_layout,
        draw_path,
        legend_handles,
        new_figure,
    )

    scene, smap = result.scene, result.scene_map
    moved = smap.moved()
    title = result.instruction if len(result.instruction) <= 60 else result.instruction[:57] + "…"
    method = "baseline: direct placements" if result.mode == "placements" else "relations + solver"
    fig, ax = new_figure(scene, f"{scene.name}: {title}\n({method})")
    if moved:
        draw_layout(ax, scene, poses=_render_poses(smap.start), alpha=_START_ALPHA, labels=False,
                    supports=False, only=moved, linestyle="--")
    draw_layout(ax, scene, poses=_render_poses(smap.poses))

    for k, item in enumerate(result.steps):
        colour = _STEP_COLOURS[k % len(_STEP_COLOURS)]
        if result.paths is not None:
            sp = result.paths[k]
            draw_path(ax, sp.approach_path, color=colour, linestyle="--", alpha=0.9)
            draw_path(ax, sp.carry_path, color=colour, linestyle="-")
            carry = np.asarray(sp.carry_path)
            at = carry[len(carry) // 2] if len(carry) > 2 else carry.mean(axis=0)
        else:
            at = 0.5 * (smap.start[item.object].xy + smap.poses[item.object].xy)
        ax.text(at[0], at[1], str(k + 1), fontsize=9, fontweight="bold", color="white",
                ha="center", va="center", zorder=95,
                bbox=dict(boxstyle="circle,pad=0.25", facecolor=colour, edgecolor="none"))

    draw_human(ax, scene.human.position, scene.human.yaw, label="human start")
    extra = [
        Patch(facecolor="#999999", alpha=_START_ALPHA, edgecolor="#555555", linestyle="--",
              label="start pose (moved)"),
        Line2D([], [], color="black", linestyle="--", label="walk to object"),
        Line2D([], [], color="black", linestyle="-", linewidth=2.0, label="carry object"),
    ]
    steps = [
        Line2D([], [], color=_STEP_COLOURS[k % len(_STEP_COLOURS)], linewidth=3,
               label=f"{k + 1}. {item.object}")
        for k, item in enumerate(result.steps)
    ]
    ax.legend(handles=legend_handles(extra + steps), loc="upper left", bbox_to_anchor=(1.02, 1.0),
              fontsize=8, frameon=False)
    fig.savefig(str(path), format="png", dpi=DPI)
    return Path(path)
