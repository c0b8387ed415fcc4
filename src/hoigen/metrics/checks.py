"""One run's motion against the bounds of metrics.bounds: the figures `hoigen eval motion` prints
and `hoigen batch` summarizes, computed once here."""

from __future__ import annotations

import os
from dataclasses import dataclass

from hoigen.errors import HoigenError

# Which tables of metrics.bounds decide whether a motion passes (`hoigen eval motion --bounds`).
BOUND_SETS = ("all", "quality", "naturalness")


@dataclass
class MotionChecks:
    """The bound figures of one motion.

    quality: per QUALITY_BOUNDS figure, {"worst", "mean" (both the value: one motion), "bound"
    ("< 0.005"), "ok"}; naturalness: data.stats.naturalness_checks of the motion.
    """

    frames: int
    fps: float
    quality: dict[str, dict]
    naturalness: dict[str, dict]

    @property
    def quality_ok(self) -> bool:
        return all(f["ok"] for f in self.quality.values())

    @property
    def naturalness_ok(self) -> bool:
        return all(f["ok"] for f in self.naturalness.values())

    def failing(self, bounds: str = "all") -> list[str]:
        """Names of the figures of the `bounds` set (BOUND_SETS) that miss their bound, quality first."""
        check_bound_set(bounds)
        tables = {"all": (self.quality, self.naturalness), "quality": (self.quality,),
                  "naturalness": (self.naturalness,)}[bounds]
        return [name for table in tables for name, f in table.items() if not f["ok"]]

    def ok(self, bounds: str = "all") -> bool:
        """Whether every figure of the `bounds` set meets its bound."""
        return not self.failing(bounds)


def check_bound_set(bounds: str) -> str:
    """`bounds` if it names a set of BOUND_SETS; HoigenError otherwise."""
    if bounds not in BOUND_SETS:
        raise HoigenError(f"--bounds {bounds!r} is not a set of bounds; choose one of {', '.join(BOUND_SETS)}.")
    return bounds


def motion_checks(run_dir: str | os.PathLike, tracked: bool = False) -> MotionChecks:
    """The bound figures of the run folder's motion.npz (tracked.npz with `tracked`), its goals
    taken from the plan beside it; hoigen.io.rundir.load_run's errors for a folder that is not a run."""
    from hoigen.data.stats import (
        naturalness_checks,
        quality_figures,
        sequence_naturalness,
        sequence_quality,
    )
    from hoigen.io.rundir import load_run
    from hoigen.metrics.bounds import QUALITY_BOUNDS, meets_bound

    run = load_run(run_dir)
    motion = run.pick(tracked)
    goals = {n: g.model_dump() for n, g in run.plan.goals().items()} if run.plan is not None else {}
    figures = quality_figures(*sequence_quality(motion, run.body, run.scene, goals))
    quality = {name: {"worst": float(v), "mean": float(v), "bound": " ".join(map(str, QUALITY_BOUNDS[name])),
                      "ok": meets_bound(name, v)} for name, v in figures.items()}
    natural = naturalness_checks(sequence_naturalness(motion, run.body, run.scene))
    return MotionChecks(motion.num_frames, motion.fps, quality, natural)
