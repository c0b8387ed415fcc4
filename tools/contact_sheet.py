"""Contact sheet of a run: one still per named moment of each interaction (approach, reach, lift,
carry, put-down, release, turn), rendered with the preview renderer, in one PNG grid — for
judging procedural or generated motion by eye.

    MUJOCO_GL=egl python tools/contact_sheet.py RUN_DIR OUT.png [--size 320x240]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

# The moments of an interaction segment, as (label, phase name, where in the phase 0..1).
MOMENTS = (
    ("approach", None, 0.8),  # in the navigation segment before it
    ("reach", "reach", 0.7),
    ("lift", "lift", 0.8),
    ("carry", "carry", 0.5),
    ("put down", "put_down", 0.8),
    ("release", "release", 0.6),
)


def _turn_frame(motion, a: int, b: int) -> int | None:
    """The frame of fastest heading change in [a, b) (None if nothing turns)."""
    from hoigen.geometry.rotations import axis_angle_to_matrix, heading_yaw_from_root

    if b - a < 3:
        return None
    R = axis_angle_to_matrix(np.asarray(motion.root_orient[a:b], float))
    yaw = np.unwrap([heading_yaw_from_root(r) for r in R])
    rate = np.abs(np.gradient(yaw))
    return a + int(np.argmax(rate)) if rate.max() > np.radians(1.0) else None


def frames_of(motion) -> list[tuple[str, int]]:
    """(label, frame) of every moment of every interaction, plus the sharpest turn of each walk."""
    out = []
    segs = motion.segments
    for k, s in enumerate(segs):
        if s["kind"] != "interaction":
            continue
        obj = s.get("object", "")
        nav = segs[k - 1] if k and segs[k - 1]["kind"] == "navigation" else None
        for label, phase, w in MOMENTS:
            if phase is None:
                if nav is not None:
                    a, b = nav["frames"]
                    out.append((f"{obj}: {label}", int(a + w * (b - a - 1))))
                    t = _turn_frame(motion, a, b)
                    if t is not None:
                        out.append((f"{obj}: turn", t))
                continue
            ph = [p for p in s.get("phases", []) if p["name"] == phase]
            if ph:
                a, b = ph[0]["frames"]
                out.append((f"{obj}: {label}", int(a + w * max(b - a - 1, 0))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("out")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--cols", type=int, default=7)
    a = ap.parse_args(argv)
    import imageio.v2 as imageio
    from PIL import Image, ImageDraw

    from hoigen.io.rundir import load_run
    from hoigen.io.video import PreviewScene, follow_camera

    run = load_run(a.run_dir)
    w, h = (int(v) for v in a.size.split("x"))
    moments = frames_of(run.motion)
    scene = PreviewScene(run.motion, run.body, run.scene, (w, h))
    cams = follow_camera(run.motion, scene.tracks)
    tiles = []
    with scene.renderer() as draw:
        for label, t in moments:
            img = Image.fromarray(np.asarray(draw(t, cams[t])))
            ImageDraw.Draw(img).text((6, 6), f"{label} #{t}", fill=(0, 0, 0))
            tiles.append(np.asarray(img))
    cols = min(a.cols, max(1, len(tiles)))
    rows = -(-len(tiles) // cols)
    sheet = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile[..., :3]
    imageio.imwrite(a.out, sheet)
    print(f"wrote {a.out}: {len(tiles)} stills")
    return 0


if __name__ == "__main__":
    sys.exit(main())
