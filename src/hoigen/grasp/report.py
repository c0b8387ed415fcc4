"""What `hoigen grasp` writes: an optimized grasp as JSON (object frame) and a picture of the
hand(s) on the object (matplotlib: an overview and a close-up along the surface per hand, hand
points coloured by how far they are from the object's surface).
"""

from __future__ import annotations

import numpy as np
import trimesh

from hoigen.body.hand import flexion_angles, hand_model, hand_points_from_angles
from hoigen.body.skeleton import BodyModel
from hoigen.grasp.optimizer import CONTACT_TOL_M, PENETRATION_TOL_M, GraspResult
from hoigen.grasp.types import HandGrasp

GRASP_DOC_VERSION = 1
CLOSE_UP_MARGIN_M = 0.04  # the close-up shows the hand's box plus this


def hand_surface(body: BodyModel, hand: HandGrasp) -> np.ndarray:
    """(N, 3) surface points of a grasping hand, object frame."""
    model = hand_model(body, hand.side)
    return hand_points_from_angles(model, flexion_angles(model, hand.pose), hand.wrist_R, hand.wrist_t)


def grasp_doc(result: GraspResult, source: dict) -> dict:
    """The JSON document of an optimized grasp. source: what was grasped (category or mesh, size)."""
    g = result.grasp
    hands = []
    for hg, oc in zip(g.hands, result.hands):
        hands.append({
            "side": hg.side, "wrist_R": np.round(hg.wrist_R, 6).tolist(), "wrist_t": np.round(hg.wrist_t, 6).tolist(),
            "pose": np.round(hg.pose, 6).tolist(), "palm_normal": np.round(hg.normal, 6).tolist(),
            "contacts": np.round(oc.contacts, 6).tolist(),
            "contact_distance_m": np.round(oc.contact_distance_m, 6).tolist(),
            "penetration_m": round(oc.penetration_m, 6),
        })
    return {
        "version": GRASP_DOC_VERSION, "frame": "object (bottom-centre origin, front +y)", **source,
        "provider": g.provider, "style": g.style, "passed": result.passed,
        "thresholds": {"contact_m": CONTACT_TOL_M, "penetration_m": PENETRATION_TOL_M},
        "energy": round(result.energy, 6), "start_energy": round(result.start_energy, 6),
        "terms": {k: round(v, 6) for k, v in result.terms.items()},
        "candidates_passed": result.candidates_passed, "wall_s": round(result.wall_s, 3),
        "stance": {"facing_rad": g.facing_rad, "lateral_m": g.lateral_m, "near_face_m": g.near_face_m},
        "hands": hands,
    }


def draw_grasp(path, body: BodyModel, mesh: trimesh.Trimesh, result: GraspResult, sdf, title: str = "") -> None:
    """Write a PNG: the object with the hand(s), then a close-up of each hand seen along the
    surface. Hand points: blue outside, green within the contact band, red inside the object by
    more than the penetration threshold; contact points black."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    hands = result.grasp.hands
    fig = plt.figure(figsize=(5 * (1 + len(hands)), 5), dpi=110)
    pts = [hand_surface(body, h) for h in hands]
    dist = [sdf(p) for p in pts]
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]

    def panel(k, lo, hi, elev, azim, name):
        ax = fig.add_subplot(1, 1 + len(hands), k, projection="3d")
        ax.add_collection3d(Poly3DCollection(tri, facecolor=(0.8, 0.75, 0.65, 0.35), edgecolor=(0.4, 0.4, 0.4, 0.3),
                                             linewidths=0.3))
        for p, d, oc in zip(pts, dist, result.hands):
            colour = np.where(d < -PENETRATION_TOL_M, "red", np.where(d < CONTACT_TOL_M, "green", "royalblue"))
            ax.scatter(*p.T, c=colour, s=4, depthshade=False)
            ax.scatter(*oc.contacts.T, c="black", s=22, marker="x", depthshade=False)
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x"), ax.set_ylabel("y"), ax.set_zlabel("z")

    lo, hi = np.asarray(mesh.bounds, float)
    allp = np.concatenate(pts)
    lo, hi = np.minimum(lo, allp.min(0)), np.maximum(hi, allp.max(0))
    panel(1, lo, hi, 20, -60, title or "grasp")
    for k, (h, p, oc) in enumerate(zip(hands, pts, result.hands)):
        c_lo, c_hi = p.min(0) - CLOSE_UP_MARGIN_M, p.max(0) + CLOSE_UP_MARGIN_M
        side_dir = np.cross(h.normal, [0.0, 0.0, 1.0])  # along the surface, horizontal
        if np.linalg.norm(side_dir) < 1e-6:
            side_dir = np.array([1.0, 0.0, 0.0])
        azim = float(np.degrees(np.arctan2(side_dir[1], side_dir[0])))
        panel(2 + k, c_lo, c_hi, 10, azim,
              f"{h.side}: contacts <= {np.abs(oc.contact_distance_m).max() * 1000:.1f} mm, "
              f"penetration {oc.penetration_m * 1000:.1f} mm")
    fig.suptitle(("passed" if result.passed else "FAILED the thresholds") +
                 f" - energy {result.energy:.2f} (from {result.start_energy:.2f})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
