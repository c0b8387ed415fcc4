"""Execution-plan order (paper §4.2): things on top of a mover move first, things going onto a
support move after it has arrived, and a spot is cleared before something is put there.

The LLM's order is kept when it is valid; otherwise the plan is repaired with the stable
topological sort closest to it, and a note says why.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import networkx as nx
import shapely

from hoigen.conventions import action_text, object_noun
from hoigen.errors import PlanError
from hoigen.planner.relations import PlanItem
from hoigen.planner.solver import (
    OVERLAP_AREA_M2,
    RESTING_TOLERANCE_M,
    SceneMap,
    heights_overlap,
    scene_bodies,
    standing_on,
)

if TYPE_CHECKING:
    from hoigen.scene import Scene


def unchanged_objects(plan: list[PlanItem], scene_map: SceneMap) -> list[str]:
    """Plan objects whose target equals their start (within 1 cm and 1°)."""
    return [
        item.object
        for item in plan
        if item.object in scene_map.poses
        and not scene_map.poses[item.object].changed_from(scene_map.start[item.object])
    ]


def unchanged_error(names: list[str]) -> str:
    """The sentence fed back to the LLM for plan objects that do not move."""
    quoted = ", ".join(f"'{n}'" for n in names)
    verb = "does" if len(names) == 1 else "do"
    them = "it" if len(names) == 1 else "them"
    return (
        f"The plan handles {quoted}, which {verb} not move (the relations leave {them} where "
        f"{them} already {'is' if len(names) == 1 else 'are'}); remove those steps or give "
        f"{them} relations that put {them} somewhere new."
    )


def _overlaps(scene: Scene, a: str, pose_a, b: str, pose_b) -> bool:
    bodies = scene_bodies(scene)
    ba, bb = bodies[a], bodies[b]
    za0, za1 = ba.z_range(pose_a)
    zb0, zb1 = bb.z_range(pose_b)
    if not heights_overlap(za0, za1, zb0, zb1):
        return False
    fa = ba.footprint_at(pose_a.xy, pose_a.yaw_rad)
    fb = bb.footprint_at(pose_b.xy, pose_b.yaw_rad)
    return bool(shapely.intersects(fa, fb)) and fa.intersection(fb).area > OVERLAP_AREA_M2


def order_steps(scene: Scene, program, scene_map: SceneMap) -> tuple[list[PlanItem], list[str]]:
    """The execution plan in a valid order, and notes on every change made to the LLM's plan.

    Objects that move but are missing from the plan are appended with the default action;
    plan objects that do not move are dropped (the validator reports them to the LLM first).
    Raises PlanError when the constraints form a cycle (e.g. two objects swapping places).
    """
    notes: list[str] = []
    moved = set(scene_map.moved())
    items: list[PlanItem] = []
    seen: set[str] = set()
    for item in program.plan:
        if item.object in seen:
            notes.append(f"dropped a second plan step for {item.object}.")
            continue
        seen.add(item.object)
        if item.object not in moved:
            notes.append(f"dropped the plan step for {item.object}, which does not move.")
            continue
        items.append(item)
    for name in scene_map.moved():
        if name not in seen:
            items.append(PlanItem(object=name, action=action_text(object_noun(scene.object(name).category))))
            notes.append(f"added a plan step for {name}, which moves but was not in the plan.")

    bodies = scene_bodies(scene)
    start, target = scene_map.start, scene_map.poses
    names = [i.object for i in items]
    index = {n: k for k, n in enumerate(names)}
    graph = nx.DiGraph()
    graph.add_nodes_from(names)

    def need(first: str, then: str, why: str) -> None:
        if first != then and not graph.has_edge(first, then):
            graph.add_edge(first, then, why=why)

    for name in names:
        below = standing_on(bodies, start, name, RESTING_TOLERANCE_M)
        if below in index:
            need(name, below, f"{name} stands on {below}")
        onto = standing_on(bodies, target, name, RESTING_TOLERANCE_M)
        if onto in index:
            need(onto, name, f"{name} goes onto {onto}")
    for name in names:
        for other in names:
            if other != name and _overlaps(scene, name, target[name], other, start[other]):
                need(other, name, f"{name} goes where {other} stands")

    try:
        cycle = nx.find_cycle(graph)
    except nx.NetworkXNoCycle:
        cycle = None
    if cycle:
        why = "; ".join(graph.edges[u, v]["why"] for u, v in cycle)
        raise PlanError(
            f"The plan cannot be ordered ({why}); move one of these objects to a free spot "
            "instead."
        )

    order_ok = all(index[u] < index[v] for u, v in graph.edges)
    if order_ok:
        return items, notes
    order = list(nx.lexicographical_topological_sort(graph, key=index.__getitem__))
    reasons = [
        graph.edges[u, v]["why"] for u, v in graph.edges if index[u] > index[v]
    ]
    notes.append(
        "reordered the plan to " + " → ".join(order) + " because " + "; ".join(reasons) + "."
    )
    by_name = {i.object: i for i in items}
    return [by_name[n] for n in order], notes


def step_poses(scene_map: SceneMap, items: list[PlanItem]) -> list[tuple]:
    """(start Pose, goal Pose) per step."""
    return [(scene_map.start[i.object], scene_map.poses[i.object]) for i in items]

