"""The segments of a motion file (DESIGN §3 `segments`), built in one place for synthesis and the
corpus: a navigation segment walks to an object, an interaction segment handles it, with its
action text, grasp style, contact phases per hand and the named phases of its clip. Frame ranges
are [start, end) in the motion's frames.
"""

from __future__ import annotations

from hoigen.conventions import SIDES

CONTACT_PHASE_NAMES = ("pre_contact", "contact", "post_contact")
NO_CONTACT = "none"


def contact_phases(first: int, end: int, contact: dict[str, tuple[int, int]]) -> dict[str, dict[str, list[int]]]:
    """Per hand, an interaction's [first, end) split into pre-contact / contact / post-contact
    from that hand's contact frames [grasp, release + 1); a hand that never touches has only
    NO_CONTACT over the whole range."""
    out = {}
    for s in SIDES:
        if s in contact:
            g, r = contact[s]
            out[s] = dict(zip(CONTACT_PHASE_NAMES, ([first, g], [g, r], [r, end])))
        else:
            out[s] = {NO_CONTACT: [first, end]}
    return out


def navigation_segment(first: int, end: int, obj: str | None, **extra) -> dict:
    """A walk [first, end) toward `obj` (None: a walk with no object)."""
    return {"kind": "navigation", "frames": [first, end], "object": obj, **extra}


def interaction_segment(first: int, end: int, obj: str, action: str, grasp_style: str,
                        contact: dict[str, tuple[int, int]], phases: list[dict], **extra) -> dict:
    """The handling of `obj` over [first, end): `contact` per grasping hand in motion frames,
    `phases` as [{"name", "frames": [start, end)}]."""
    return {"kind": "interaction", "frames": [first, end], "object": obj, **extra, "action": action,
            "grasp": grasp_style, "contact_phases": contact_phases(first, end, contact), "phases": phases}
