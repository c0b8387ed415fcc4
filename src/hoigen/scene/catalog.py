"""The object catalog: procedural, watertight meshes for the object kinds hoigen knows.

Every mesh is in the object frame (DESIGN §2): origin at the centre of the bottom face of its
bounding box, front along local +y, z up, bottom at z = 0. Geometry is built from primitives
joined with manifold3d booleans, so every mesh is a closed solid with positive volume.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.affinity
import trimesh
from shapely.geometry import Polygon, box as shapely_box

from hoigen.scene.mesh import fit_to_size

# Unknown categories that give a `size` become a plain box of that size.
BOX_CATEGORY = "box"
_ROUND_SECTIONS = 32  # segments of round parts (table tops, lamp shades, bins)
_ROD_SECTIONS = 12  # segments of thin rods (legs, poles, hooks)


@dataclass(frozen=True)
class SupportTop:
    """A flat top that other objects can stand on, at the category's default size.

    height_m: height of the surface above the object's bottom.
    extent: the usable area of the surface, object frame (shapely Polygon, metres).
    """

    height_m: float
    extent: Polygon


@dataclass(frozen=True)
class Category:
    """One catalog entry. `default_size` is the object-frame bbox (width x, depth y, height z)."""

    name: str
    default_size: tuple[float, float, float]
    mass_kg: float
    support_top: SupportTop | None
    description: str


# --- primitives -------------------------------------------------------------------------------


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])


def _cyl(r: float, z0: float, z1: float, x: float = 0.0, y: float = 0.0,
         sections: int = _ROUND_SECTIONS) -> trimesh.Trimesh:
    """Vertical cylinder of radius r from z0 to z1 centred on (x, y)."""
    return trimesh.creation.cylinder(radius=r, segment=[[x, y, z0], [x, y, z1]], sections=sections)


def _rod(p0, p1, r: float, sections: int = _ROD_SECTIONS) -> trimesh.Trimesh:
    """Cylinder of radius r between two points (any direction)."""
    return trimesh.creation.cylinder(radius=r, segment=[p0, p1], sections=sections)


def _frustum(r0: float, r1: float, z0: float, z1: float, sections: int = _ROUND_SECTIONS,
             rx: float = 1.0, ry: float = 1.0) -> trimesh.Trimesh:
    """Closed truncated cone, radius r0 at z0 and r1 at z1 (optionally elliptic by rx, ry)."""
    a = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(a) * rx, np.sin(a) * ry], axis=1)
    pts = np.concatenate([
        np.column_stack([ring * r0, np.full(sections, z0)]),
        np.column_stack([ring * r1, np.full(sections, z1)]),
    ])
    return trimesh.convex.convex_hull(pts)


def _rect_frustum(w0: float, d0: float, w1: float, d1: float, z0: float, z1: float) -> trimesh.Trimesh:
    """Closed tapered box: w0 x d0 at z0, w1 x d1 at z1."""
    pts = []
    for w, d, z in ((w0, d0, z0), (w1, d1, z1)):
        for sx in (-1, 1):
            for sy in (-1, 1):
                pts.append([sx * w / 2, sy * d / 2, z])
    return trimesh.convex.convex_hull(np.array(pts))


def _union(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(parts, engine="manifold")


def _minus(solid: trimesh.Trimesh, holes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.difference([solid, *holes], engine="manifold")


def _circle(r: float, sections: int = _ROUND_SECTIONS) -> Polygon:
    a = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    return Polygon(np.stack([np.cos(a) * r, np.sin(a) * r], axis=1))


def _rect(x0: float, x1: float, y0: float, y1: float) -> Polygon:
    return shapely_box(x0, y0, x1, y1)


# --- builders: natural geometry, sized close to (or exactly at) the default size -------------
# Builders for categories with a support top produce exactly the default bbox, centred, so the
# hand-written support extents below match the surface.


def _build_box(w: float, d: float, h: float) -> trimesh.Trimesh:
    return _box(-w / 2, w / 2, -d / 2, d / 2, 0.0, h)


def _build_large_box(w, d, h):
    # Cardboard box with a hand hole near the top of each side (x) face.
    body = _build_box(w, d, h)
    holes = [_box(sx * w / 2 - 0.02, sx * w / 2 + 0.02, -0.07, 0.07, h - 0.12, h - 0.08)
             for sx in (-1, 1)]
    return _minus(body, holes)


def _build_small_box(w, d, h):
    # Box with a lid that overhangs the body by 5 mm.
    lid = 0.03
    body = _box(-w / 2 + 0.005, w / 2 - 0.005, -d / 2 + 0.005, d / 2 - 0.005, 0.0, h - lid + 0.001)
    return _union([body, _box(-w / 2, w / 2, -d / 2, d / 2, h - lid, h)])


def _build_plastic_box(w, d, h):
    # Tapered storage bin with a lid and a grip lip on each short side.
    lid = 0.03
    body = _rect_frustum(w - 0.09, d - 0.07, w - 0.03, d - 0.02, 0.0, h - lid + 0.001)
    lid_slab = _box(-w / 2 + 0.02, w / 2 - 0.02, -d / 2, d / 2, h - lid, h)
    lips = [_box(sx * (w / 2 - 0.02) - 0.02 * (sx < 0), sx * (w / 2 - 0.02) + 0.02 * (sx > 0),
                 -0.08, 0.08, h - lid - 0.02, h - 0.005) for sx in (-1, 1)]
    return _union([body, lid_slab, *lips])


def _build_wood_chair(w, d, h):
    seat_z0, seat_z1 = 0.42, 0.46
    leg = 0.04
    xs, ys = w / 2 - leg / 2, d / 2 - leg / 2
    parts = [_box(-w / 2, w / 2, -d / 2, d / 2, seat_z0, seat_z1)]
    for sx in (-1, 1):
        # front legs stop at the seat, back legs run up as the backrest posts
        parts.append(_box(sx * xs - leg / 2, sx * xs + leg / 2, ys - leg / 2, ys + leg / 2, 0.0, seat_z0 + 0.01))
        parts.append(_box(sx * xs - leg / 2, sx * xs + leg / 2, -ys - leg / 2, -ys + leg / 2, 0.0, h))
        # side stretchers
        parts.append(_box(sx * xs - 0.01, sx * xs + 0.01, -ys, ys, 0.14, 0.17))
    for z0, z1 in ((0.62, 0.68), (0.80, h)):  # backrest rails between the back posts (at -y)
        parts.append(_box(-xs, xs, -d / 2 + 0.005, -d / 2 + 0.03, z0, z1))
    parts.append(_box(-xs, xs, -0.01, 0.01, 0.14, 0.17))  # cross stretcher
    return _union(parts)


def _build_white_chair(w, d, h):
    # Moulded plastic chair: thick seat, round legs, full backrest panel, armrests.
    seat_z0, seat_z1 = 0.40, 0.44
    parts = [_box(-w / 2 + 0.02, w / 2 - 0.02, -d / 2, d / 2, seat_z0, seat_z1)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_cyl(0.022, 0.0, seat_z0 + 0.01, sx * (w / 2 - 0.05), sy * (d / 2 - 0.05),
                              sections=_ROD_SECTIONS))
        # armrest: bar from the backrest to a post near the front
        parts.append(_box(sx * (w / 2) - 0.04 * (sx > 0), sx * (w / 2) + 0.04 * (sx < 0),
                          -d / 2 + 0.02, d / 2 - 0.08, 0.61, 0.64))
        parts.append(_box(sx * (w / 2 - 0.02) - 0.015, sx * (w / 2 - 0.02) + 0.015,
                          d / 2 - 0.12, d / 2 - 0.09, seat_z1 - 0.01, 0.62))
    parts.append(_box(-w / 2 + 0.02, w / 2 - 0.02, -d / 2, -d / 2 + 0.04, seat_z1 - 0.01, h))
    return _union(parts)


def _build_table(w, d, h, top=0.04, leg=0.06, inset=0.05, apron=0.08):
    parts = [_box(-w / 2, w / 2, -d / 2, d / 2, h - top, h)]
    lx, ly = w / 2 - inset - leg / 2, d / 2 - inset - leg / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_box(sx * lx - leg / 2, sx * lx + leg / 2, sy * ly - leg / 2, sy * ly + leg / 2,
                              0.0, h - top + 0.001))
    z0, z1 = h - top - apron, h - top + 0.001
    for sy in (-1, 1):
        parts.append(_box(-lx, lx, sy * ly - 0.01, sy * ly + 0.01, z0, z1))
    for sx in (-1, 1):
        parts.append(_box(sx * lx - 0.01, sx * lx + 0.01, -ly, ly, z0, z1))
    return _union(parts)


def _build_large_table(w, d, h):
    return _build_table(w, d, h)


def _build_small_table(w, d, h):
    # Round side table on a pedestal.
    r = min(w, d) / 2
    parts = [
        _cyl(r, h - 0.03, h),
        _cyl(0.04, 0.02, h - 0.029, sections=_ROD_SECTIONS + 4),
        _cyl(0.22 * r / 0.30, 0.0, 0.03),
    ]
    mesh = _union(parts)
    if abs(w - d) > 1e-9:
        mesh.apply_scale([w / min(w, d), d / min(w, d), 1.0])
    return mesh


def _build_desk(w, d, h):
    top = 0.03
    parts = [_box(-w / 2, w / 2, -d / 2, d / 2, h - top, h)]
    parts.append(_box(-w / 2 + 0.01, -w / 2 + 0.04, -d / 2 + 0.02, d / 2 - 0.02, 0.0, h - top + 0.001))
    # drawer pedestal on the right, with grooves between the drawer fronts (+y face)
    px0 = w / 2 - 0.42
    pedestal = _box(px0, w / 2 - 0.01, -d / 2 + 0.02, d / 2 - 0.02, 0.0, h - top + 0.001)
    grooves = [_box(px0 + 0.02, w / 2 - 0.03, d / 2 - 0.03, d / 2, z - 0.004, z + 0.004)
               for z in (0.24, 0.48)]
    parts.append(_minus(pedestal, grooves))
    # modesty panel at the back (-y)
    parts.append(_box(-w / 2 + 0.03, px0 + 0.001, -d / 2 + 0.02, -d / 2 + 0.04, 0.35, h - top + 0.001))
    return _union(parts)


def _build_monitor(w, d, h):
    # Base, neck and electronics housing behind the screen; the screen face is the +y side.
    panel = 0.035
    parts = [
        _box(-0.12, 0.12, -d / 2, d / 2 - 0.03, 0.0, 0.015),
        _box(-0.025, 0.025, -d / 2 + 0.03, -d / 2 + 0.06, 0.01, 0.30),
        _box(-0.15, 0.15, -d / 2 + 0.055, d / 2 - panel + 0.001, 0.16, 0.34),
        _box(-w / 2, w / 2, d / 2 - panel, d / 2, 0.10, h),
    ]
    return _union(parts)


def _build_tv(w, d, h):
    # Pedestal stand, back housing at -y, thin screen panel facing +y.
    parts = [
        _box(-0.28, 0.28, -d / 2, d / 2, 0.0, 0.02),
        _box(-0.04, 0.04, -0.05, -0.01, 0.015, 0.20),
        _box(-0.42 * w / 1.25, 0.42 * w / 1.25, -0.07, 0.001, 0.18, 0.58 * h / 0.80),
        _box(-w / 2, w / 2, 0.0, 0.04, 0.09, h),
    ]
    return _union(parts)


def _build_floor_lamp(w, d, h):
    shade_h = 0.30
    parts = [
        _cyl(0.15, 0.0, 0.03),
        _cyl(0.015, 0.02, h - shade_h + 0.02, sections=_ROD_SECTIONS),
        _frustum(w / 2, w / 2 * 0.6, h - shade_h, h),
    ]
    return _union(parts)


def _build_clothes_stand(w, d, h):
    r = w / 2
    parts = [
        _box(-r, r, -0.025, 0.025, 0.0, 0.04),
        _box(-0.025, 0.025, -r, r, 0.0, 0.04),
        _cyl(0.02, 0.03, h - 0.04, sections=_ROD_SECTIONS),
        _cyl(0.03, h - 0.05, h, sections=_ROD_SECTIONS),
    ]
    for z, rr in ((h - 0.20, 0.16), (h - 0.42, 0.13)):
        for k in range(4):
            a = np.pi / 4 + k * np.pi / 2
            tip = [rr * np.cos(a), rr * np.sin(a), z + 0.08]
            parts.append(_rod([0.0, 0.0, z], tip, 0.01, sections=8))
    return _union(parts)


def _build_tripod(w, d, h):
    # Three splayed legs (one at the back, two at the front), centre column and camera plate.
    head_z = h - 0.12
    foot_r = d * 2 / 3  # legs at 90, 210, 330 degrees span 1.5 r in y and sqrt(3) r in x
    parts = [
        _cyl(0.045, head_z, head_z + 0.04, sections=16),
        _cyl(0.015, head_z * 0.45, h - 0.03, sections=_ROD_SECTIONS),
        _box(-0.05, 0.05, -0.03, 0.03, h - 0.03, h),
    ]
    for a in (-np.pi / 2, np.pi / 6, 5 * np.pi / 6):
        foot = [foot_r * np.cos(a), foot_r * np.sin(a) + foot_r / 4, 0.012]
        top = [0.03 * np.cos(a), 0.03 * np.sin(a), head_z + 0.01]
        parts.append(_rod(top, foot, 0.012, sections=8))
    return _union(parts)


def _build_trash_can(w, d, h):
    r = min(w, d) / 2
    wall = 0.008
    outer = _frustum(r * 0.87, r, 0.0, h)
    inner = _frustum(r * 0.87 - wall, r - wall, 0.015, h + 0.05)
    return _minus(outer, [inner])


def _build_suitcase(w, d, h):
    # Shell, front pocket (+y), wheels at the bottom, telescopic handle at the back top.
    shell_d = d - 0.03
    y0 = -d / 2
    parts = [
        _box(-w / 2, w / 2, y0, y0 + shell_d, 0.05, h - 0.08),
        _box(-w / 2 + 0.05, w / 2 - 0.05, y0 + shell_d - 0.001, d / 2, 0.15, h - 0.20),
        _box(-0.09, -0.07, y0 + 0.02, y0 + 0.05, h - 0.081, h - 0.02),
        _box(0.07, 0.09, y0 + 0.02, y0 + 0.05, h - 0.081, h - 0.02),
        _box(-0.10, 0.10, y0 + 0.015, y0 + 0.055, h - 0.025, h),
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = sx * (w / 2 - 0.04), y0 + shell_d / 2 + sy * (shell_d / 2 - 0.04)
            parts.append(_rod([cx - 0.012, cy, 0.03], [cx + 0.012, cy, 0.03], 0.03, sections=16))
    return _union(parts)


def _build_sofa(w, d, h):
    seat_z, cushion = 0.42, 0.06
    arm, back = 0.18, 0.20
    parts = [_box(-w / 2, w / 2, -d / 2, d / 2, 0.06, seat_z)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_box(sx * (w / 2 - 0.08) - 0.03, sx * (w / 2 - 0.08) + 0.03,
                              sy * (d / 2 - 0.08) - 0.03, sy * (d / 2 - 0.08) + 0.03, 0.0, 0.07))
        parts.append(_box(sx * (w / 2 - arm) - arm * (sx < 0), sx * (w / 2 - arm) + arm * (sx > 0),
                          -d / 2, d / 2, seat_z - 0.01, 0.65))
    inner = w / 2 - arm
    parts.append(_box(-inner, -0.005, -d / 2 + back - 0.001, d / 2, seat_z - 0.01, seat_z + cushion))
    parts.append(_box(0.005, inner, -d / 2 + back - 0.001, d / 2, seat_z - 0.01, seat_z + cushion))
    parts.append(_box(-w / 2, w / 2, -d / 2, -d / 2 + back, seat_z - 0.01, h))  # backrest at -y
    return _union(parts)


def _build_bed(w, d, h):
    head = 0.05
    parts = [
        _box(-w / 2, w / 2, -d / 2 + head - 0.001, d / 2, 0.10, 0.35),
        _box(-w / 2 + 0.02, w / 2 - 0.02, -d / 2 + head - 0.001, d / 2 - 0.02, 0.349, 0.58),
        _box(-w / 2, w / 2, -d / 2, -d / 2 + head, 0.0, h),  # headboard at -y
    ]
    for sx in (-1, 1):
        parts.append(_box(sx * (w / 2 - 0.05) - 0.03, sx * (w / 2 - 0.05) + 0.03,
                          d / 2 - 0.08, d / 2 - 0.02, 0.0, 0.101))
    return _union(parts)


def _build_shelf(w, d, h):
    # Bookcase open at the front (+y): back panel at -y, three compartments.
    side, back, board = 0.02, 0.02, 0.03
    solid = _build_box(w, d, h)
    inner_h = (h - 0.05 - board - 2 * board) / 3
    cavities = []
    z = 0.05
    for _ in range(3):
        cavities.append(_box(-w / 2 + side, w / 2 - side, -d / 2 + back, d / 2 + 0.01, z, z + inner_h))
        z += inner_h + board
    return _minus(solid, cavities)


def _build_door(w, d, h):
    # Door leaf with a lever handle on each face; the leaf is centred in depth.
    leaf = 0.04
    parts = [_box(-w / 2, w / 2, -leaf / 2, leaf / 2, 0.0, h)]
    hx, hz = w / 2 - 0.08, 1.0
    for sy in (-1, 1):
        parts.append(_rod([hx, 0.0, hz], [hx, sy * (d / 2 - 0.015), hz], 0.01, sections=12))
        y_in, y_out = sy * (d / 2 - 0.03), sy * d / 2
        parts.append(_box(hx - 0.12, hx + 0.01, min(y_in, y_out), max(y_in, y_out), hz - 0.01, hz + 0.01))
    return _union(parts)


def _build_yoga_mat(w, d, h):
    return _build_box(w, d, h)


# --- the table ----------------------------------------------------------------------------------


def _top(height_m: float, extent: Polygon) -> SupportTop:
    return SupportTop(height_m=height_m, extent=extent)


def _full_top(w: float, d: float, h: float) -> SupportTop:
    return _top(h, _rect(-w / 2, w / 2, -d / 2, d / 2))


_ENTRIES: list[tuple[Category, Callable[..., trimesh.Trimesh]]] = [
    (Category("large_box", (0.60, 0.45, 0.45), 4.0, _full_top(0.60, 0.45, 0.45),
              "Cardboard moving box with hand holes in its short sides."), _build_large_box),
    (Category("small_box", (0.35, 0.30, 0.25), 1.5, _full_top(0.35, 0.30, 0.25),
              "Small lidded cardboard box, carried with one or two hands."), _build_small_box),
    (Category("plastic_box", (0.55, 0.40, 0.30), 2.0, _top(0.30, _rect(-0.255, 0.255, -0.20, 0.20)),
              "Tapered plastic storage bin with a lid and grip lips."), _build_plastic_box),
    (Category("wood_chair", (0.45, 0.50, 0.90), 5.0, _top(0.46, _rect(-0.205, 0.205, -0.205, 0.25)),
              "Wooden chair: four legs, seat at 0.46 m, slatted backrest at the back."),
     _build_wood_chair),
    (Category("white_chair", (0.50, 0.52, 0.82), 2.5, _top(0.44, _rect(-0.21, 0.21, -0.22, 0.26)),
              "White moulded plastic chair with armrests and a solid backrest."), _build_white_chair),
    (Category("large_table", (1.60, 0.90, 0.75), 30.0, _full_top(1.60, 0.90, 0.75),
              "Rectangular dining or work table on four legs."), _build_large_table),
    (Category("small_table", (0.60, 0.60, 0.50), 6.0, _top(0.50, _circle(0.30)),
              "Round side table on a pedestal base."), _build_small_table),
    (Category("monitor", (0.55, 0.20, 0.45), 4.5, None,
              "Computer monitor on a stand; the screen faces the front."), _build_monitor),
    (Category("floor_lamp", (0.40, 0.40, 1.70), 5.0, None,
              "Floor lamp: round base, pole and conical shade."), _build_floor_lamp),
    (Category("clothes_stand", (0.50, 0.50, 1.75), 4.0, None,
              "Coat rack: cross base, pole and two rings of hooks."), _build_clothes_stand),
    (Category("tripod", (0.61, 0.53, 1.50), 2.5, None,
              "Camera tripod with three splayed legs and a mounting plate."), _build_tripod),
    (Category("trash_can", (0.30, 0.30, 0.40), 1.5, None,
              "Round open-top waste bin."), _build_trash_can),
    (Category("suitcase", (0.45, 0.25, 0.70), 5.0, None,
              "Upright wheeled suitcase with a telescopic handle at the back."), _build_suitcase),
    (Category("tv", (1.25, 0.25, 0.80), 15.0, None,
              "Flat-screen TV on a pedestal stand; the screen faces the front."), _build_tv),
    (Category("sofa", (2.00, 0.90, 0.85), 45.0, _top(0.48, _rect(-0.82, 0.82, -0.25, 0.45)),
              "Three-seat sofa with armrests; backrest at the back, seat at 0.48 m."), _build_sofa),
    (Category("bed", (1.60, 2.10, 1.00), 60.0, _top(0.58, _rect(-0.78, 0.78, -1.0, 1.03)),
              "Double bed, headboard at the back, mattress top at 0.58 m."), _build_bed),
    (Category("shelf", (0.90, 0.35, 1.20), 25.0, _full_top(0.90, 0.35, 1.20),
              "Bookcase with three open compartments facing the front."), _build_shelf),
    (Category("door", (0.90, 0.16, 2.05), 25.0, None,
              "Door leaf with a lever handle on each face."), _build_door),
    (Category("desk", (1.20, 0.60, 0.75), 30.0, _full_top(1.20, 0.60, 0.75),
              "Office desk with a drawer pedestal on the right and a modesty panel at the back."),
     _build_desk),
    (Category("yoga_mat", (0.61, 1.83, 0.006), 1.5, _full_top(0.61, 1.83, 0.006),
              "Yoga mat lying flat on the floor; its length runs front to back."), _build_yoga_mat),
]

CATEGORIES: dict[str, Category] = {c.name: c for c, _ in _ENTRIES}
_BUILDERS: dict[str, Callable[..., trimesh.Trimesh]] = {c.name: b for c, b in _ENTRIES}
_BUILDERS[BOX_CATEGORY] = _build_box


# --- public API ---------------------------------------------------------------------------------


@functools.lru_cache(maxsize=256)
def _cached_mesh(category: str, size: tuple[float, float, float]) -> trimesh.Trimesh:
    if category == BOX_CATEGORY:
        return _build_box(*size)
    default = np.array(CATEGORIES[category].default_size)
    mesh = _BUILDERS[category](*default)
    fit_to_size(mesh, size)
    mesh.merge_vertices()
    if not mesh.is_watertight or mesh.volume <= 0:  # a bug in a builder, not a user error
        raise RuntimeError(f"catalog mesh for {category!r} is not a closed solid")
    return mesh


def catalog_mesh(category: str, size=None) -> trimesh.Trimesh:
    """A fresh watertight mesh of `category`, object frame, with bbox `size` (default size if None).

    size: (3,) width x, depth y, height z in metres; geometry is scaled anisotropically to it.
    `category` may be "box" (requires `size`) for a plain box.
    """
    if category != BOX_CATEGORY and category not in CATEGORIES:
        raise KeyError(f"unknown catalog category {category!r}")
    if size is None:
        if category == BOX_CATEGORY:
            raise ValueError("the 'box' category needs a size")
        size = CATEGORIES[category].default_size
    key = tuple(round(float(s), 9) for s in size)
    if len(key) != 3 or min(key) <= 0:
        raise ValueError(f"size must be three positive numbers, got {size!r}")
    return _cached_mesh(category, key).copy()


def support_top(category: str, size=None) -> SupportTop | None:
    """The category's support top scaled to `size` (x, y by the footprint, height by z)."""
    if category == BOX_CATEGORY:
        if size is None:
            raise ValueError("the 'box' category needs a size")
        w, d, h = (float(s) for s in size)
        return _full_top(w, d, h)
    cat = CATEGORIES[category]
    if cat.support_top is None:
        return None
    if size is None:
        return cat.support_top
    sx, sy, sz = (float(s) / float(d) for s, d in zip(size, cat.default_size))
    extent = shapely.affinity.scale(cat.support_top.extent, xfact=sx, yfact=sy, origin=(0, 0))
    return SupportTop(height_m=cat.support_top.height_m * sz, extent=extent)


def closest_category(name: str) -> str | None:
    """The catalog id most similar to `name` (for "did you mean" hints), or None."""
    import difflib

    norm = name.strip().lower().replace(" ", "_").replace("-", "_")
    if norm in CATEGORIES:
        return norm
    hits = difflib.get_close_matches(norm, list(CATEGORIES), n=1, cutoff=0.6)
    if hits:
        return hits[0]
    for cat in CATEGORIES:  # "table" -> "large_table", "lamp" -> "floor_lamp"
        if norm and (norm in cat.split("_") or cat.replace("_", "") == norm.replace("_", "")):
            return cat
    return None

