"""`hoigen run`: plan → synthesize → exports, each stage resumable from its recorded input hash.

The run folder holds `run.json`, a manifest with, per stage, the hash of its inputs, its output
files and its wall time. A stage is skipped when its outputs exist and its input hash is
unchanged; `force=True` redoes every stage. Each stage writes its own outputs atomically.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hoigen import __version__
from hoigen.conventions import (
    GLB_FILE,
    MOTION_FILE,
    PLAN_FILE,
    PLAN_PICTURE,
    PREVIEW_FILE,
    RUN_MANIFEST,
    SCENE_FILE,
)
from hoigen.errors import HoigenError
from hoigen.io import jsontext
from hoigen.io.atomic import write_text
from hoigen.planner.llm.base import DEFAULT_DEADLINE_S
from hoigen.usertext import plain


@dataclass
class StageResult:
    name: str
    outputs: list[str]
    seconds: float
    skipped: bool


@dataclass
class RunResult:
    out_dir: Path
    stages: list[StageResult] = field(default_factory=list)


def _sha256_bytes(*parts: bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return h.hexdigest()


def _load_manifest(out_dir: Path) -> dict:
    path = out_dir / RUN_MANIFEST
    if not path.exists():
        return {"version": __version__, "stages": {}}
    try:
        data = jsontext.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        data = None
    if not isinstance(data, dict) or not isinstance(data.get("stages", {}), dict):
        return {"version": __version__, "stages": {}}  # not ours: every stage is redone
    data.setdefault("stages", {})
    return data


def _save_manifest(out_dir: Path, manifest: dict) -> None:
    write_text(out_dir / RUN_MANIFEST, json.dumps(manifest, indent=2) + "\n", force=True)


def run_pipeline(
    scene_path: str | Path,
    instruction: str,
    out_dir: str | Path,
    *,
    llm: str = "offline",
    llm_base_url: str | None = None,
    seed: int = 0,
    generator: str = "procedural",
    render: bool = True,
    video_fps: int = 15,
    video_size: tuple[int, int] = (640, 360),
    force: bool = False,
    on_stage: Callable[[str, str], None] | None = None,
    llm_timeout_s: float = DEFAULT_DEADLINE_S,
    options: dict | None = None,
) -> RunResult:
    """Run every stage into `out_dir`; `on_stage(name, status)` reports 'start'/'done'/'skipped'.
    options: the generator's own keyword options (synthesis.make_generator), part of the
    synthesize stage's inputs.

    Every option is checked before the first stage runs. A folder holding a run of another
    scene or instruction is only replaced with `force`.
    """
    scene_path = Path(scene_path)
    out_dir = Path(out_dir)
    if not scene_path.exists():
        raise HoigenError(f"scene file {plain(scene_path)} does not exist; pass --scene PATH to a scene.json.")
    if not instruction.strip():
        raise HoigenError("the instruction is empty; pass --instruction \"…\" with what the person should do.")
    from hoigen.io.atomic import check_out_dir, make_out_dir, remove_stale_temps
    from hoigen.planner.llm import make_backend
    from hoigen.planner.pipeline import check_llm_timeout, plan_input_hash
    from hoigen.scene import load_scene
    from hoigen.synthesis import check_generator

    scene = load_scene(scene_path)  # a bad scene fails here, before the run folder is made
    check_llm_timeout(llm_timeout_s)
    make_backend(llm, base_url=llm_base_url, deadline_s=llm_timeout_s)  # a bad --llm fails before any stage
    check_generator(generator, options)
    if render:
        from hoigen.io.video import check_video_options

        video_size = check_video_options(video_fps, video_size)
    check_out_dir(out_dir)
    if out_dir.is_dir():
        remove_stale_temps(out_dir)  # left by a run that was killed (maybe before its manifest)
    if out_dir.exists() and not (out_dir / RUN_MANIFEST).exists() and any(out_dir.iterdir()) and not force:
        raise HoigenError(
            f"{plain(out_dir)} holds files that are not a hoigen run; choose an empty --out folder or pass --force."
        )
    plan_hash = plan_input_hash(scene_path, instruction, llm, seed, baseline=False)
    manifest = _load_manifest(out_dir)
    inputs = {"scene_hash": scene.digest(), "instruction": instruction.strip()}
    recorded = manifest.get("inputs")
    if isinstance(recorded, dict) and recorded != inputs and not force:
        what = "instruction" if recorded.get("scene_hash") == inputs["scene_hash"] else "scene"
        raise HoigenError(
            f"{plain(out_dir)} holds a run of another {what}; pass --force to replace it or choose another --out."
        )
    manifest["inputs"] = inputs
    make_out_dir(out_dir)
    result = RunResult(out_dir)
    notify = on_stage or (lambda name, status: None)

    def stage(name: str, inputs_hash: str, outputs: list[str], work: Callable[[], None]) -> None:
        recorded = manifest["stages"].get(name)
        recorded = recorded if isinstance(recorded, dict) else {}  # a hand-edited manifest
        have = all((out_dir / o).exists() for o in outputs)
        if not force and have and recorded.get("input_hash") == inputs_hash:
            result.stages.append(StageResult(name, outputs, recorded.get("seconds", 0.0), True))
            notify(name, "skipped")
            return
        notify(name, "start")
        t0 = time.perf_counter()
        work()
        seconds = time.perf_counter() - t0
        manifest["stages"][name] = {"input_hash": inputs_hash, "outputs": outputs, "seconds": round(seconds, 3)}
        _save_manifest(out_dir, manifest)
        result.stages.append(StageResult(name, outputs, seconds, False))
        notify(name, "done")

    # --- plan ---
    from hoigen.planner.pipeline import plan_scene

    def do_plan() -> None:
        plan_scene(
            scene_path, instruction, llm=llm, llm_base_url=llm_base_url,
            out_dir=out_dir, baseline=False, seed=seed, force=True, llm_timeout_s=llm_timeout_s,
        )

    stage("plan", plan_hash, [PLAN_FILE, PLAN_PICTURE, SCENE_FILE], do_plan)

    # --- synthesize ---
    from hoigen.synthesis import synthesize

    synth_hash = _sha256_bytes((out_dir / PLAN_FILE).read_bytes(), generator.encode(), str(seed).encode(),
                               *([json.dumps(options, sort_keys=True).encode()] if options else []))

    def do_synth() -> None:
        synthesize(out_dir, generator=generator, out=out_dir / MOTION_FILE, seed=seed, force=True, options=options)

    stage("synthesize", synth_hash, [MOTION_FILE], do_synth)

    # --- exports ---
    if render:
        from hoigen.io.rundir import load_run

        motion_hash = _sha256_bytes((out_dir / MOTION_FILE).read_bytes())
        loaded: list = []  # the run folder, loaded once for both exports and only if one runs

        def run_dir():
            if not loaded:
                loaded.append(load_run(out_dir))
            return loaded[0]

        def do_glb() -> None:
            from hoigen.io.gltf import export_glb

            run = run_dir()
            export_glb(run.motion, run.body, run.scene, out_dir / GLB_FILE, force=True)

        def do_video() -> None:
            from hoigen.io.video import render_video

            run = run_dir()
            render_video(run.motion, run.body, run.scene, out_dir / PREVIEW_FILE,
                         fps=video_fps, size=video_size, force=True)

        stage("export", motion_hash, [GLB_FILE], do_glb)
        video_hash = _sha256_bytes(motion_hash.encode(), f"{video_fps}:{video_size}".encode())
        stage("render", video_hash, [PREVIEW_FILE], do_video)
    return result
