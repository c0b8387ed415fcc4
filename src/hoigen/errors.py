"""User-facing errors: one sentence naming the problem and what to do.

Errors a user can cause (bad input files, missing models, unreachable goals) raise `HoigenError`
or a subclass; the CLI prints the message and exits non-zero. Bugs raise ordinary exceptions.
"""

from __future__ import annotations


class HoigenError(Exception):
    """An error the user can fix; `str(err)` is the whole message shown to them."""


class SceneError(HoigenError):
    """A scene file or scene object is invalid."""


class MotionFileError(HoigenError):
    """A motion.npz file is missing keys, has wrong shapes or non-finite values."""


class PlanError(HoigenError):
    """A relation program, plan or path cannot be produced or is invalid."""


class OutputExistsError(HoigenError):
    """An output file exists and --force was not given."""


class SynthesisError(HoigenError):
    """A plan step the generator cannot turn into motion for a reason the user can change (an
    object no hand can hold, no room to stand beside it). Bugs inside a generator are not this."""


class NoGraspError(SynthesisError):
    """No grasp of an object can be found (no graspable faces, nothing within reach)."""
