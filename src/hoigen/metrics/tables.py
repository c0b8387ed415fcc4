"""`hoigen eval interaction` and `hoigen eval navigation`: held-out corpus windows, one row per
generator ("row maker"), the paper's rows above ours, as markdown, JSON and one bar plot per
column.

A row maker turns a held-out ground-truth sequence into evaluated windows: for each window
start, a Sequence and the frames (L,) of it that stand for the window's L frames. The procedural
rows re-run the whole task once and map frames (metrics.baseline); a motion model samples each
window from its conditions. Model rows plug in by name through ROW_MAKERS; until the diffusion
models are installed they are listed as not available, with the reason, and never as numbers.
"""

from __future__ import annotations

import importlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoigen.conventions import WINDOW_FRAMES
from hoigen.errors import HoigenError
from hoigen.metrics.windows import (
    INTERACTION_COLUMNS,
    NAVIGATION_COLUMNS,
    Tracks,
    sequence_tracks,
    summarize,
    window_figures,
    window_index,
)
from hoigen.registry import Registry

# The paper's tables (REFERENCE.md; FullBodyManipulation and HumanML3D): cm, CC in %, IV in cm^3.
PAPER_INTERACTION_ROWS: dict[str, dict[str, float]] = {
    "CNet+GRIP": {"T_xy": 3.58, "H_feet": 2.50, "FS": 0.45, "C_prec": 0.90, "C_rec": 0.64, "C_F1": 0.70, "CC": 3.99, "IV": 49.00,
                      "MPJPE": 14.33, "T_obj": 11.55, "O_obj": 0.93},
    "CNet": {"T_xy": 3.26, "H_feet": 2.68, "FS": 0.43, "C_prec": 0.91, "C_rec": 0.81, "C_F1": 0.84, "CC": 3.54, "IV": 48.56,
                 "MPJPE": 14.32, "T_obj": 10.56, "O_obj": 1.06},
    "C+RNet": {"T_xy": 2.81, "H_feet": 2.89, "FS": 0.33, "C_prec": 0.91, "C_rec": 0.95, "C_F1": 0.92, "CC": 3.84, "IV": 24.78,
                   "MPJPE": 15.96, "T_obj": 12.57, "O_obj": 0.73},
    "C+R+FNet": {"T_xy": 2.81, "H_feet": 2.89, "FS": 0.33, "C_prec": 0.91, "C_rec": 0.95, "C_F1": 0.92, "CC": 5.53, "IV": 19.06,
                     "MPJPE": 15.96, "T_obj": 12.57, "O_obj": 0.73},
}
PAPER_NAVIGATION_ROWS: dict[str, dict[str, float]] = {"navigation model": {"T_xy": 4.00, "H_feet": 1.48, "FS": 0.58,
                                                                               "MPJPE": 10.87}}
DEFAULT_SPLITS = ("test", "test_unseen")


@dataclass
class Evaluated:
    """What a row maker returns for one ground-truth sequence: per window start, the evaluated
    Sequence and the frames (WINDOW_FRAMES,) of it standing for the window's frames."""

    windows: list[tuple[object, np.ndarray]]


class RowMaker:
    """One row of a table: `label`, `unavailable()` (None, or why the row cannot be made), and
    `evaluate(gt_motion, entry, gt_sequence, starts, seed, shared) -> Evaluated`; `shared` is a
    dict the rows of one held-out sequence share (the procedural re-run is made once for two rows)."""

    label: str = ""
    ground_truth: bool = False  # the row of the held-out windows themselves (no reference columns)

    def unavailable(self) -> str | None:
        return None

    def evaluate(self, motion, entry: dict, gt, starts: list[int], seed: int, shared: dict) -> Evaluated:
        raise NotImplementedError


class GroundTruthRows(RowMaker):
    """The held-out windows themselves: the reference-free columns of the data."""

    label = "ground truth (held-out windows)"
    ground_truth = True

    def evaluate(self, motion, entry, gt, starts, seed, shared):
        return Evaluated([(gt, window_index(s, gt.num_frames)[0]) for s in starts])


class ProceduralRows(RowMaker):
    """The procedural generator re-run from the same conditions (metrics.baseline), frames mapped
    by the same clock or aligned by phase."""

    def __init__(self, aligned: bool):
        self.aligned = aligned
        self.label = "procedural, phase-aligned" if aligned else "procedural"

    def evaluate(self, motion, entry, gt, starts, seed, shared):
        from hoigen.metrics.baseline import (
            phase_aligned_map,
            rerun_interaction,
            rerun_locomotion,
            same_clock_map,
        )

        if "procedural_rerun" not in shared:
            rerun = rerun_interaction if entry["kind"] == "interaction" else rerun_locomotion
            shared["procedural_rerun"] = rerun(motion, entry, seed)
        run = shared["procedural_rerun"]
        if self.aligned:
            fmap = phase_aligned_map(gt.phases or [], gt.num_frames, run.phases or [], run.num_frames)
        else:
            fmap = same_clock_map(gt.num_frames, run.num_frames)
        return Evaluated([(run, fmap[window_index(s, gt.num_frames)[0]]) for s in starts])


class ModelRows(RowMaker):
    """A motion-model row (CNet, C+RNet, C+R+FNet, the navigation model). The interaction
    package provides `hoigen.interaction.evaluation.sample_windows(stage, gt, starts, seed,
    motion=, entry=)` returning one Sequence of WINDOW_FRAMES frames per start, sampled from that
    window's conditions (first frame, object start and end pose, waypoints every 30 frames, text)."""

    PROVIDER = "hoigen.interaction.evaluation"

    def __init__(self, stage: str):
        self.stage = stage
        self.label = stage

    def _sampler(self) -> Callable | str:
        try:
            module = importlib.import_module(self.PROVIDER)
        except ImportError:
            return "diffusion models not installed"
        sampler = getattr(module, "sample_windows", None)
        if sampler is None:
            return f"{self.PROVIDER} has no sample_windows"
        ready = getattr(module, "unavailable", None)
        reason = ready(self.stage) if callable(ready) else None
        return reason if reason else sampler

    def unavailable(self) -> str | None:
        s = self._sampler()
        return s if isinstance(s, str) else None

    def evaluate(self, motion, entry, gt, starts, seed, shared):
        sampler = self._sampler()
        if isinstance(sampler, str):
            raise HoigenError(f"row {self.stage} is not available: {sampler}.")
        seqs = sampler(self.stage, gt, starts, seed, motion=motion, entry=entry)
        return Evaluated([(s, np.arange(WINDOW_FRAMES)) for s in seqs])


ROW_MAKERS: Registry[RowMaker] = Registry("evaluation row", {
    "ground-truth": "hoigen.metrics.tables:GroundTruthRows",
    "procedural": "hoigen.metrics.tables:_procedural",
    "procedural-aligned": "hoigen.metrics.tables:_procedural_aligned",
    "CNet": "hoigen.metrics.tables:_cnet",
    "C+RNet": "hoigen.metrics.tables:_crnet",
    "C+R+FNet": "hoigen.metrics.tables:_crfnet",
    "navigation": "hoigen.metrics.tables:_navigation",
})
register_row_maker = ROW_MAKERS.register
INTERACTION_ROWS = ("ground-truth", "procedural", "procedural-aligned", "CNet", "C+RNet", "C+R+FNet")
NAVIGATION_ROWS = ("ground-truth", "procedural", "procedural-aligned", "navigation")


def _procedural() -> RowMaker:
    return ProceduralRows(aligned=False)


def _procedural_aligned() -> RowMaker:
    return ProceduralRows(aligned=True)


def _cnet() -> RowMaker:
    return ModelRows("CNet")


def _crnet() -> RowMaker:
    return ModelRows("C+RNet")


def _crfnet() -> RowMaker:
    return ModelRows("C+R+FNet")


def _navigation() -> RowMaker:
    return ModelRows("navigation")


# --- the evaluation -----------------------------------------------------------------------------


@dataclass
class TableResult:
    """One table: per split, per row label, the column summaries (or why the row is missing)."""

    kind: str  # "interaction" or "navigation"
    columns: tuple
    paper: dict[str, dict[str, float]]
    splits: dict[str, dict[str, dict]] = field(default_factory=dict)
    sequences: dict[str, list[str]] = field(default_factory=dict)
    seconds: float = 0.0

    def as_json(self) -> dict:
        return {"kind": self.kind, "units": {k: u for k, _, u, _ in self.columns},
                "better": {k: b for k, _, _, b in self.columns}, "paper": self.paper, "splits": self.splits,
                "sequences": self.sequences, "seconds": round(self.seconds, 1)}


def _supports(motion, entry) -> tuple:
    """Posed world meshes of the static objects of a corpus sequence's scene (its supports)."""
    from hoigen.scene import object_geometry, parse_scene

    scene = parse_scene(motion.meta["scene"], check_geometry=False)
    return tuple(object_geometry(scene, o.name).posed_mesh(o.position, o.yaw_rad)
                 for o in scene.objects if o.name != entry.get("object"))


def _sequence_figures(corpus: str, kind: str, split: str, entry: dict, rows: tuple[str, ...], seed: int) -> dict:
    """{row label: [window figures]} of one held-out sequence for the rows that can be made."""
    from hoigen.data.sequence import sequence_from_motion
    from hoigen.data.windows import window_starts
    from hoigen.io.motion import load_motion

    makers = [ROW_MAKERS.make(name) for name in rows]
    motion = load_motion(Path(corpus) / entry["file"])
    gt = sequence_from_motion(motion, entry, split, source="corpus")
    supports = _supports(motion, entry) if kind == "interaction" else ()
    ref = sequence_tracks(gt, supports=supports)
    starts = window_starts(gt.num_frames)
    cache: dict[int, Tracks] = {id(gt): ref}
    shared: dict = {}
    out: dict[str, list[dict]] = {}
    for m in makers:
        if m.unavailable():
            continue
        ev = m.evaluate(motion, entry, gt, starts, seed, shared)
        figs = out.setdefault(m.label, [])
        for s, (seq, idx) in zip(starts, ev.windows):
            if id(seq) not in cache:
                cache[id(seq)] = sequence_tracks(seq, supports=supports)
            ref_idx, mask = window_index(s, gt.num_frames)
            figs.append(window_figures(cache[id(seq)], idx, ref, ref_idx, mask, with_reference=not m.ground_truth))
    return out


def _init_worker(folders: dict) -> None:
    import torch

    torch.set_num_threads(1)
    if folders:
        from hoigen.interaction.evaluation import use_models

        use_models(**folders)


def _work(job: tuple) -> dict:
    return _sequence_figures(*job)


def evaluate_table(corpus: str | Path, kind: str, splits: tuple[str, ...] = DEFAULT_SPLITS,
                   rows: tuple[str, ...] | None = None, limit: int | None = None, seed: int = 0,
                   progress: Callable[[int, int, str], None] | None = None, workers: int = 1) -> TableResult:
    """The interaction (kind "interaction") or navigation (kind "locomotion" sequences) table of
    a corpus's held-out splits: every window (120 frames, stride 30) of at most `limit`
    sequences per split, one row per row maker in `rows`. workers > 1: that many processes,
    one held-out sequence each at a time (one torch thread each); the same figures."""
    from hoigen.data.sequence import SPLITS, _split_lookup, read_index

    t0 = time.perf_counter()
    seq_kind = {"interaction": "interaction", "navigation": "locomotion"}[kind]
    columns = INTERACTION_COLUMNS if kind == "interaction" else NAVIGATION_COLUMNS
    rows = tuple(rows or (INTERACTION_ROWS if kind == "interaction" else NAVIGATION_ROWS))
    for s in splits:
        if s not in SPLITS:
            raise HoigenError(f"unknown split {s!r}; choose from {', '.join(SPLITS)}.")
    makers = {name: ROW_MAKERS.make(name) for name in rows}
    missing = {m.label: m.unavailable() for m in makers.values()}
    index = read_index(corpus)
    lookup = _split_lookup(index)
    result = TableResult(kind, columns, PAPER_INTERACTION_ROWS if kind == "interaction" else PAPER_NAVIGATION_ROWS)
    todo = []
    for split in splits:
        entries = [e for e in index["sequences"] if e.get("kind") == seq_kind and lookup.get(int(e["index"])) == split]
        todo.append((split, entries[:limit] if limit is not None else entries))
    total = sum(len(e) for _, e in todo)
    if total == 0:
        raise HoigenError(f"{corpus} has no {seq_kind} sequences in the split(s) {', '.join(splits)}; make a larger "
                          "corpus (`hoigen data synth --sequences 200`) or pass other --split names.")
    jobs = [(str(corpus), kind, split, entry, rows, int(seed)) for split, entries in todo for entry in entries] \
        if any(not r for r in missing.values()) else []
    per_job: list[dict] = []
    done = 0
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from hoigen.interaction import evaluation as model_rows

        # spawn: a forked torch (its thread pool already started here) can hang in the child.
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                 initargs=(dict(model_rows._folders),)) as pool:
            for job, figs in zip(jobs, pool.map(_work, jobs, chunksize=1)):
                per_job.append(figs)
                done += 1
                if progress:
                    progress(done, total, job[3]["id"])
    else:
        for job in jobs:
            per_job.append(_work(job))
            done += 1
            if progress:
                progress(done, total, job[3]["id"])
    k = 0
    for split, entries in todo:
        result.sequences[split] = [e["id"] for e in entries]
        per_row: dict[str, list[dict]] = {m.label: [] for m in makers.values()}
        for _ in entries if jobs else []:
            for label, figs in per_job[k].items():
                per_row[label].extend(figs)
            k += 1
        result.splits[split] = {}
        for m in makers.values():
            label = m.label
            if missing[label]:
                result.splits[split][label] = {"available": False, "reason": missing[label]}
            else:
                result.splits[split][label] = {"available": True, "windows": len(per_row[label]),
                                               "figures": summarize(per_row[label], columns)}
    result.seconds = time.perf_counter() - t0
    return result


# --- output ------------------------------------------------------------------------------------


def _fmt(v: float | None, key: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.2f}"


def markdown(result: TableResult) -> str:
    """The table(s) as markdown: per split, the paper's rows (marked), then ours."""
    cols = result.columns
    head = "| method | " + " | ".join(f"{h}{' ' + u if u and u not in ('%', 'frames') else ''}"
                                       f"{'↓' if b == 'lower' else '↑'}" for _, h, u, b in cols) + " | windows |"
    sep = "|" + "---|" * (len(cols) + 2)
    out = []
    for split, rows in result.splits.items():
        n = len(result.sequences.get(split, []))
        if n == 0:
            out.append(f"**{result.kind}, split `{split}`**: no held-out sequences of this kind.\n")
            continue
        out.append(f"**{result.kind}, split `{split}`** ({n} held-out sequences; paper rows on "
                   f"{'FullBodyManipulation' if result.kind == 'interaction' else 'HumanML3D'})\n")
        out.append(head)
        out.append(sep)
        for name, figs in result.paper.items():
            out.append(f"| paper: {name} | " + " | ".join(_fmt(figs.get(k), k) for k, *_ in cols) + " | — |")
        for label, row in rows.items():
            if not row["available"]:
                out.append(f"| {label} | not available: {row['reason']} |" + " |" * len(cols))
                continue
            out.append(f"| {label} | " + " | ".join(_fmt(row["figures"][k]["mean"], k) for k, *_ in cols)
                       + f" | {row['windows']} |")
        out.append("")
    return "\n".join(out)


def write_outputs(result: TableResult, out_dir: Path, force: bool = False) -> list[Path]:
    """Write <kind>.json, <kind>.md and one bar plot PNG per column into `out_dir` (atomically;
    existing files only with `force`). Returns the paths written."""
    from hoigen.io.atomic import check_writable, write_bytes, write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js, md = out_dir / f"{result.kind}.json", out_dir / f"{result.kind}.md"
    pngs = {k: out_dir / f"{result.kind}_{k}.png" for k, *_ in result.columns}
    for p in (js, md, *pngs.values()):
        check_writable(p, force)
    plots = {k: _bar_png(result, k) for k in pngs}
    write_text(js, json.dumps(result.as_json(), indent=1) + "\n", force=force)
    write_text(md, markdown(result) + "\n", force=force)
    for k, data in plots.items():
        write_bytes(pngs[k], data, force=force)
    return [js, md, *pngs.values()]


def _bar_png(result: TableResult, key: str) -> bytes:
    """One column as a bar chart (paper rows grey, ours coloured per split), PNG bytes."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, header, unit, better = next(c for c in result.columns if c[0] == key)
    labels, values, colours = [], [], []
    for name, figs in result.paper.items():
        if key in figs:
            labels.append(f"paper: {name}")
            values.append(figs[key])
            colours.append("0.6")
    palette = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for i, (split, rows) in enumerate(result.splits.items()):
        for label, row in rows.items():
            v = row["figures"][key]["mean"] if row["available"] else None
            if v is None:
                continue
            labels.append(f"{label} [{split}]")
            values.append(v)
            colours.append(palette[i % len(palette)])
    fig, ax = plt.subplots(figsize=(7, 0.4 * max(len(labels), 3) + 1.0))
    ax.barh(range(len(values)), values, color=colours)
    ax.set_yticks(range(len(values)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(f"{header}{' (' + unit + ')' if unit else ''}, {better} is better")
    ax.set_title(f"{result.kind}: {header}")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
