"""`hoigen batch`: many (scene, instruction) jobs from a JSONL file, one run folder each made by
hoigen.run.run_pipeline, optionally in parallel worker processes or as tasks on a Ray cluster
(hoigen.batch_ray). A failed job is recorded and never stops the others; DIR/batch.json holds one
row per job (status, seconds, bounds met).

Every job is checked before any runs. A job whose recorded row still describes its run folder
(same inputs, same motion.npz) is skipped at once; any other job goes through run_pipeline,
which itself skips the stages whose inputs did not change.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from hoigen import __version__, batch_ray
from hoigen.conventions import BATCH_FILE, MAX_SEED, MOTION_FILE, RUN_MANIFEST
from hoigen.errors import HoigenError
from hoigen.io import jsontext
from hoigen.usertext import plain

BATCH_FILE_VERSION = 1
JOB_REQUIRED_KEYS = ("scene", "instruction")
JOB_OPTIONAL_KEYS = ("name", "seed", "generator", "llm")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")  # one portable folder name
_NAME_HASH_CHARS = 8  # hex digits of the instruction's hash in a default name


@dataclass(frozen=True)
class Job:
    """One line of a jobs file, checked, with the batch's defaults filled in.

    line: 1-based line number in the jobs file; name: the run folder's name inside the batch
    folder; scene: the scene.json (a relative path in the file is resolved against its folder).
    """

    line: int
    name: str
    scene: Path
    instruction: str
    seed: int
    generator: str
    llm: str

    def key(self, render: bool) -> str:
        """sha256 of everything the job's run folder depends on (the plan's input hash of
        run_pipeline, generator, exports, hoigen version): a recorded row of another key is redone."""
        from hoigen.planner.pipeline import plan_input_hash

        h = hashlib.sha256(plan_input_hash(self.scene, self.instruction, self.llm, self.seed, False).encode())
        for part in (self.generator, str(bool(render)), __version__):
            h.update(b"\0" + part.encode("utf-8"))
        return h.hexdigest()


@dataclass(frozen=True)
class RunOptions:
    """What every job of a batch shares: render (motion.glb and preview.mp4), force (redo every
    stage, replace another run in the folder), llm_base_url (the server of openai:MODEL jobs)."""

    render: bool = True
    force: bool = False
    llm_base_url: str | None = None


@dataclass
class JobRow:
    """One job's outcome: a row of the summary table and of batch.json.

    status: "ok" (ran), "skipped" (nothing to redo) or "failed"; seconds: wall time in this batch;
    bounds: "yes", "no (figure, ...)" or "" without a motion; failing: the figures that miss
    their bound; error: the failure's sentence; key / motion_sha256 / outputs: what the row
    describes (Job.key, the motion file's sha256, the run folder's files), so a later batch can
    trust it.
    """

    job: str
    status: str
    seconds: float
    bounds: str = ""
    failing: list[str] = field(default_factory=list)
    error: str = ""
    traceback: str = ""
    scene: str = ""
    instruction: str = ""
    key: str = ""
    motion_sha256: str = ""
    outputs: list[str] = field(default_factory=list)


@dataclass
class BatchResult:
    """What run_batch did: one row per job in the jobs file's order, the batch.json written, and
    where the jobs ran ("this process", "2 worker processes", "Ray cluster at …")."""

    out_dir: Path
    rows: list[JobRow]
    path: Path
    seconds: float
    ran_on: str = "this process"

    @property
    def failed(self) -> list[JobRow]:
        return [r for r in self.rows if r.status == "failed"]


# --- reading the jobs file ---------------------------------------------------------------------


def default_name(scene: Path, instruction: str) -> str:
    """The run folder name of a job without one: a slug of the scene file's stem and the first
    hex digits of the instruction's sha256 ("living-room-3f2a9c1e")."""
    slug = re.sub(r"[^a-z0-9]+", "-", scene.stem.lower()).strip("-")[:60] or "scene"
    digest = hashlib.sha256(instruction.strip().encode("utf-8")).hexdigest()[:_NAME_HASH_CHARS]
    return f"{slug}-{digest}"


def _json_type(value: object) -> str:
    """How a message calls the JSON type of `value`."""
    if isinstance(value, bool):
        return "true/false"
    return {dict: "an object", list: "a list", str: "a string", int: "a number", float: "a number",
            type(None): "null"}.get(type(value), type(value).__name__)


def _parse_line(text: str, where: str) -> dict:
    """The JSON object on one line of a jobs file; HoigenError for anything else."""
    def pairs(items: list[tuple[str, object]]) -> dict:
        seen = set()
        for k, _ in items:
            if k in seen:
                raise HoigenError(f"{where} gives {plain(k)!r} twice; give each key once.")
            seen.add(k)
        return dict(items)

    try:
        entry = json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as err:
        raise HoigenError(f"{where} is not JSON ({err.msg}); write one JSON object per line, e.g. "
                          '{"scene": "room.json", "instruction": "tidy up"}.') from None
    except (RecursionError, ValueError):  # nested too deeply, or an integer with too many digits
        raise HoigenError(f"{where} is not JSON the parser takes (nested too deeply or a number too long); "
                          "write one flat JSON object per line.") from None
    if not isinstance(entry, dict):
        raise HoigenError(f"{where} is {_json_type(entry)}, not a JSON object; write one object per line with "
                          '"scene" and "instruction".')
    missing = [k for k in JOB_REQUIRED_KEYS if k not in entry]
    if missing:
        raise HoigenError(f"{where} has no {missing[0]!r}; every job needs \"scene\" and \"instruction\".")
    unknown = [k for k in entry if k not in JOB_REQUIRED_KEYS + JOB_OPTIONAL_KEYS]
    if unknown:
        raise HoigenError(f"{where} has the unknown key {plain(unknown[0], 60)!r}; a job takes "
                          f"{', '.join(JOB_REQUIRED_KEYS + JOB_OPTIONAL_KEYS)}.")
    return entry


def _text_field(entry: dict, key: str, where: str, default: str | None = None) -> str:
    """entry[key] as a non-empty string (default when absent); HoigenError otherwise."""
    value = entry.get(key, default)
    if not isinstance(value, str) or not value.strip():
        raise HoigenError(f"{where}: {key!r} must be a non-empty string, not {_json_type(value)}; "
                          f"fix the line's {key!r}.")
    return value


def _seed_field(entry: dict, where: str, default: int) -> int:
    value = entry.get("seed", default)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise HoigenError(f"{where}: 'seed' must be a whole number from 0 to {MAX_SEED}, not {plain(value, 40)}; "
                          "fix the line's seed.")
    return value


def _resolve_llm(llm: str, base: Path) -> str:
    """`llm` with a relative replay:FILE resolved against the jobs file's folder `base`."""
    kind, sep, arg = llm.partition(":")
    if kind.strip().lower() == "replay" and arg.strip() and not Path(arg.strip()).is_absolute():
        return f"{kind}{sep}{base / arg.strip()}"
    return llm


def _make_job(entry: dict, line: int, base: Path, where: str, *, seed: int, generator: str, llm: str) -> Job:
    """A Job from one parsed line, its values checked for type and form; HoigenError naming the line."""
    scene = Path(_text_field(entry, "scene", where))
    scene = scene if scene.is_absolute() else base / scene
    instruction = _text_field(entry, "instruction", where)
    name = _text_field(entry, "name", where, default_name(scene, instruction))
    if not _NAME_RE.match(name) or name == BATCH_FILE:
        raise HoigenError(f"{where}: the name {plain(name, 60)!r} is not a folder name a batch can use; give "
                          "letters, digits, '.', '_' or '-' (at most 100, starting with a letter or digit).")
    if not scene.is_file():
        raise HoigenError(f"{where}: the scene {plain(scene)} does not exist; fix the path (a relative path "
                          "starts at the jobs file's folder).")
    llm = _resolve_llm(_text_field(entry, "llm", where, llm), base)
    return Job(line, name, scene, instruction, _seed_field(entry, where, seed),
               _text_field(entry, "generator", where, generator), llm)


def _check_parts(job: Job, where: str, llm_base_url: str | None, checked: set[tuple[str, str]]) -> None:
    """HoigenError naming the line unless the job's scene loads and its planner and generator
    exist; `checked` holds the parts already checked (a batch often shares one scene)."""
    from hoigen.planner.llm import make_backend
    from hoigen.scene import load_scene
    from hoigen.synthesis import GENERATOR_REGISTRY

    checks = {("scene", str(job.scene)): lambda: load_scene(job.scene),
              ("llm", job.llm): lambda: make_backend(job.llm, base_url=llm_base_url),
              ("generator", job.generator): lambda: GENERATOR_REGISTRY.factory(job.generator)}
    for part, check in checks.items():
        if part in checked:
            continue
        try:
            check()
        except HoigenError as err:
            raise HoigenError(f"{where}: {err}") from None
        checked.add(part)


def read_jobs(path: str | os.PathLike, *, seed: int = 0, generator: str = "procedural",
              llm: str = "offline", llm_base_url: str | None = None) -> list[Job]:
    """Every job of the JSONL file `path` (blank lines ignored), checked: each line one JSON
    object with scene and instruction, an existing valid scene, a known generator and planner,
    one run folder name per job. seed / generator / llm are the defaults of jobs that do not give
    their own (llm_base_url: the OpenAI-compatible server of every openai:MODEL). HoigenError
    naming the first bad line otherwise."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or ("not UTF-8 text" if isinstance(err, UnicodeDecodeError) else err)
        raise HoigenError(f"cannot read the jobs file {plain(path)} ({reason}); pass a JSONL file with one job "
                          "per line.") from None
    base = path.resolve().parent
    jobs: list[Job] = []
    lines_of: dict[str, int] = {}
    checked: set[tuple[str, str]] = set()
    for number, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        where = f"{plain(path.name, 60)} line {number}"
        job = _make_job(_parse_line(text, where), number, base, where, seed=seed, generator=generator, llm=llm)
        if job.name in lines_of:
            raise HoigenError(f"{where}: its run folder name {job.name!r} is also line {lines_of[job.name]}'s; give "
                              'one of them another "name".')
        _check_parts(job, where, llm_base_url, checked)
        lines_of[job.name] = number
        jobs.append(job)
    if not jobs:
        raise HoigenError(f"the jobs file {plain(path)} holds no jobs; write one JSON object per line with "
                          '"scene" and "instruction".')
    return jobs


# --- running one job -----------------------------------------------------------------------------


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def bounds_text(failing: list[str]) -> str:
    """The table's "bounds met" cell: "yes", or "no (figure, ...)" naming the figures that miss."""
    return "yes" if not failing else f"no ({', '.join(failing)})"


def _failed_row(job: Job, seconds: float, error: str, trace: str = "") -> JobRow:
    return JobRow(job.name, "failed", round(seconds, 3), error=error, traceback=trace, scene=str(job.scene),
                  instruction=job.instruction)


def run_job(job: Job, out_dir: str | os.PathLike, options: RunOptions = RunOptions()) -> JobRow:
    """Run `job` into out_dir/job.name with run_pipeline and check its motion against the bounds
    of `hoigen eval motion`; any exception becomes a failed row (with its traceback when it is a
    bug rather than a HoigenError)."""
    from hoigen.metrics.checks import motion_checks
    from hoigen.run import run_pipeline

    run_dir = Path(out_dir) / job.name
    t0 = time.perf_counter()
    try:
        result = run_pipeline(job.scene, job.instruction, run_dir, llm=job.llm, llm_base_url=options.llm_base_url,
                              seed=job.seed, generator=job.generator, render=options.render, force=options.force)
        failing = motion_checks(run_dir).failing("all")
    except HoigenError as err:
        return _failed_row(job, time.perf_counter() - t0, str(err))
    except Exception as err:  # noqa: BLE001 - a bug in a stage: recorded loudly, the other jobs go on
        return _failed_row(job, time.perf_counter() - t0,
                           f"{type(err).__name__}: {err} (a bug in hoigen; batch.json holds the traceback).",
                           traceback.format_exc())
    outputs = sorted({o for s in result.stages for o in s.outputs} | {RUN_MANIFEST})
    return JobRow(job.name, "skipped" if all(s.skipped for s in result.stages) else "ok",
                  round(time.perf_counter() - t0, 3), bounds_text(failing), failing, scene=str(job.scene),
                  instruction=job.instruction, key=job.key(options.render),
                  motion_sha256=_sha256_file(run_dir / MOTION_FILE), outputs=outputs)


def _single_thread() -> None:
    """Worker initializer: one thread each, so that N workers share the cores instead of fighting."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def _pool(workers: int) -> ProcessPoolExecutor:
    """A pool of `workers` fresh processes (forkserver where there is one, else spawn: never a
    fork of a parent that may hold threads)."""
    import multiprocessing as mp

    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method), initializer=_single_thread)


def _execute(jobs: list[Job], out_dir: Path, options: RunOptions, workers: int) -> Iterator[JobRow]:
    """The rows of `jobs` as they finish: in this process with one worker, else in a pool."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_job(job, out_dir, options)
        return
    with _pool(min(workers, len(jobs))) as pool:
        futures = {pool.submit(run_job, job, out_dir, options): job for job in jobs}
        try:
            for future in as_completed(futures):
                job = futures[future]
                try:
                    yield future.result()
                except Exception as err:  # noqa: BLE001 - the worker process died (killed, out of memory)
                    yield _failed_row(job, 0.0, f"the worker process running it stopped ({type(err).__name__}:"
                                                        f" {err}); run the batch again to retry it.")
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


# --- the batch ------------------------------------------------------------------------------------


def _recorded_rows(path: Path) -> dict[str, JobRow]:
    """The rows of an earlier batch.json by job name ({} when there is none or it is not ours)."""
    try:
        data = jsontext.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    rows = data.get("rows") if isinstance(data, dict) else None
    names = {f.name for f in fields(JobRow)}
    out = {}
    for entry in rows if isinstance(rows, list) else []:
        if isinstance(entry, dict) and set(entry) == names:
            try:
                out[entry["job"]] = JobRow(**entry)
            except TypeError:
                continue
    return out


def _still_done(row: JobRow | None, job: Job, run_dir: Path, render: bool) -> bool:
    """Whether a recorded row still describes the job's run folder: it finished, with the same
    inputs, and its files are there with the same motion.npz."""
    if row is None or row.status not in ("ok", "skipped") or row.key != job.key(render):
        return False
    if not isinstance(row.outputs, list) or not all(isinstance(o, str) and (run_dir / o).is_file()
                                                    for o in row.outputs):
        return False
    motion = run_dir / MOTION_FILE
    return motion.is_file() and _sha256_file(motion) == row.motion_sha256


def _write_rows(path: Path, jobs_file: Path, render: bool, rows: list[JobRow]) -> None:
    from hoigen.io.atomic import write_text

    data = {"version": BATCH_FILE_VERSION, "hoigen": __version__, "jobs_file": str(jobs_file.resolve()),
            "render": render, "rows": [asdict(r) for r in rows]}
    write_text(path, json.dumps(data, indent=1) + "\n", force=True)


def run_batch(
    jobs_file: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    workers: int | None = None,
    ray: str | None = None,
    generator: str = "procedural",
    llm: str = "offline",
    llm_base_url: str | None = None,
    seed: int = 0,
    render: bool = True,
    force: bool = False,
    progress: Callable[[JobRow | None, int, int], None] | None = None,
) -> BatchResult:
    """Run every job of `jobs_file` into out_dir/NAME and write out_dir/batch.json (after each
    job, so an interrupted batch resumes). workers: jobs at once in worker processes (default 1);
    ray: "auto" or a head's HOST:PORT to run each job as a task on that Ray cluster instead, at most
    `workers` at once when given (else as many as its CPUs). generator / llm / seed: defaults of
    jobs without their own; llm_base_url: the server of openai:MODEL jobs; force: redo every job.
    progress(row, done, total) is called with row None once the jobs are checked (and the cluster
    connected), then as each job ends. Bad jobs or options, a missing ray package or an unreachable
    cluster raise HoigenError before anything is written; a job's failure is only its row's."""
    from hoigen.io.atomic import check_out_dir, check_writable, make_out_dir

    t0 = time.perf_counter()
    if workers is not None and workers < 1:
        raise HoigenError(f"--workers must be at least 1, got {workers}.")
    if ray is not None:
        ray = batch_ray.check_ray_option(ray)
    jobs_file = Path(jobs_file)
    jobs = read_jobs(jobs_file, seed=seed, generator=generator, llm=llm, llm_base_url=llm_base_url)
    out_dir = check_out_dir(out_dir)
    batch_path = check_writable(out_dir / BATCH_FILE, force=True)
    recorded = {} if force else _recorded_rows(batch_path)
    with batch_ray.connect(ray) if ray is not None else contextlib.nullcontext() as cluster:
        make_out_dir(out_dir)
        return _run_jobs(jobs, jobs_file, out_dir, batch_path, recorded, RunOptions(render, force, llm_base_url),
                         workers, cluster, progress, t0)


def _run_jobs(jobs: list[Job], jobs_file: Path, out_dir: Path, batch_path: Path, recorded: dict[str, JobRow],
              options: RunOptions, workers: int | None, cluster, progress, t0: float) -> BatchResult:
    """run_batch once everything is checked and out_dir exists: skip the jobs still done, run the
    others here, in worker processes or on the Ray `cluster`, and record each row as it comes."""
    render = options.render
    rows: dict[str, JobRow] = {}
    todo = []
    for job in jobs:
        row = recorded.get(job.name)
        if _still_done(row, job, out_dir / job.name, render):
            rows[job.name] = replace(row, status="skipped", seconds=0.0)
        else:
            todo.append(job)

    def record(row: JobRow) -> None:
        rows[row.job] = row
        _write_rows(batch_path, jobs_file, render, [rows[j.name] for j in jobs if j.name in rows])
        if progress:
            progress(row, len(rows), len(jobs))

    if progress:
        progress(None, 0, len(jobs))
    for row in [rows[j.name] for j in jobs if j.name in rows]:
        record(row)
    if cluster is not None:
        ran_on = cluster.describe() + (f", at most {workers} task{'s' * (workers != 1)} at once" if workers else "")
        finished = batch_ray.execute(todo, out_dir.resolve(), options, cluster, workers)
    else:
        workers = workers or 1
        ran_on = "this process" if workers == 1 or len(todo) <= 1 else f"{min(workers, len(todo))} worker processes"
        finished = _execute(todo, out_dir, options, workers)
    with contextlib.closing(finished):  # an interrupted batch stops its workers or tasks at once
        for row in finished:
            record(row)
    return BatchResult(out_dir, [rows[j.name] for j in jobs], batch_path, time.perf_counter() - t0, ran_on)
