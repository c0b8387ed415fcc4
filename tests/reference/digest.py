"""Fingerprints of motion files, to show that a refactor leaves generated motion the same.

`motion_fingerprint(motion)` keeps, per array of a Motion, its shape, sum, sum of absolute values
and 48 evenly spaced entries (float64), plus the object names and the segments; the meta is left
out (wall-clock timings, versions). `compare(a, b)` lists what differs beyond a tolerance far
below anything visible (1e-9 relative), so a different CPU's last-bit rounding passes and any
real change of the motion does not.
"""

from __future__ import annotations

import json

import numpy as np

ARRAY_KEYS = ("trans", "root_orient", "pose_body", "pose_hand", "joints", "contacts",
              "object_trans", "object_rot")
SAMPLES = 48
RTOL = 1e-9
ATOL = 1e-9


def motion_fingerprint(motion) -> dict:
    out: dict = {}
    for k in ARRAY_KEYS:
        a = np.asarray(getattr(motion, k), dtype=np.float64)
        flat = a.reshape(-1)
        idx = np.linspace(0, len(flat) - 1, SAMPLES).round().astype(int) if len(flat) else np.zeros(0, int)
        out[k] = {"shape": list(a.shape), "sum": float(flat.sum()), "abs_sum": float(np.abs(flat).sum()),
                  "samples": [float(v) for v in flat[idx]]}
    out["object_names"] = [str(n) for n in motion.object_names]
    out["segments"] = json.loads(json.dumps(motion.segments))
    return out


def compare(expected: dict, got: dict) -> list[str]:
    """What differs between two fingerprints (empty: the same motion)."""
    bad = []
    for k in ARRAY_KEYS:
        e, g = expected[k], got[k]
        if e["shape"] != g["shape"]:
            bad.append(f"{k}: shape {g['shape']} != {e['shape']}")
            continue
        for part in ("sum", "abs_sum", "samples"):
            if not np.allclose(g[part], e[part], rtol=RTOL, atol=ATOL * max(1, len(np.atleast_1d(e[part])))):
                bad.append(f"{k}: {part} differs")
    for k in ("object_names", "segments"):
        if expected[k] != got[k]:
            bad.append(f"{k} differ")
    return bad
