"""`hoigen synthesize` (plan → motion.npz), `hoigen data synth|stats` (the procedural corpus) and
`hoigen data features` (the feature cache the motion models train on)."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import (
    console,
    generator_options,
    seed_option,
    stages_option,
    subgroup,
)
from hoigen.usertext import for_console


def _data_group(app: typer.Typer) -> typer.Typer:
    return subgroup(app, "data", "Training data: the procedural corpus, its statistics and its feature cache.")


def _progress(label: str):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                    transient=True)


def _quality_table(quality: dict, title: str):
    from rich.table import Table

    q = Table("quality figure", "worst", "mean", "bound", "ok", title=title)
    for name, f in quality.items():
        q.add_row(name, f"{f['worst']:.4g}", f"{f['mean']:.4g}", for_console(f["bound"]),
                  "[green]yes[/]" if f["ok"] else "[red]no[/]")
    return q


def _naturalness_table(checks: dict, title: str):
    from rich.table import Table

    from hoigen.metrics.naturalness import describe_where

    t = Table(title=title)
    t.add_column("figure", no_wrap=True)
    for col in ("value", "bound", "ok", "where"):
        t.add_column(col)
    for name, c in checks.items():
        value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
        ok = "" if not c["bound"] else "[green]yes[/]" if c["ok"] else "[red]no[/]"
        t.add_row(name, value, c["bound"], ok, for_console(describe_where(c["where"])))
    return t


def _naturalness_stats_table(natural: dict, title: str):
    from rich.table import Table

    t = Table(title=title)
    t.add_column("naturalness figure", no_wrap=True)
    for col in ("worst", "mean", "measured", "bound", "ok"):
        t.add_column(col)
    for name, f in natural.items():
        ok = "" if not f["bound"] else "[green]yes[/]" if f["ok"] else "[red]no[/]"
        t.add_row(name, f"{f['worst']:.4g}", f"{f['mean']:.4g}", str(f["measured"]), f["bound"], ok)
    return t


def register(app: typer.Typer) -> None:
    eval_app = subgroup(app, "eval", "Evaluate a stage against the paper's metrics.")

    @eval_app.command("motion")
    def eval_motion(
        run_dir: Path = typer.Argument(..., help="Run folder (or a motion.npz beside plan.json and scene.json)."),
        tracked: bool = typer.Option(False, "--tracked", help="Check tracked.npz instead of motion.npz."),
        as_json: bool = typer.Option(False, "--json", help="Print every figure as JSON instead of tables."),
        bounds: str = typer.Option("all", "--bounds",
                                   help="Which bounds decide the exit code: all, quality or naturalness."),
    ) -> None:
        """Check a run's motion against the quality bounds (foot sliding, contact, goals, speeds)
        and the naturalness bounds (furniture, turning, gait, fingertips); exit 1 if one fails."""
        import json
        import math

        from hoigen.metrics.checks import check_bound_set, motion_checks

        check_bound_set(bounds)
        checks = motion_checks(run_dir, tracked)
        quality, natural = checks.quality, checks.naturalness
        quality_ok, natural_ok = checks.quality_ok, checks.naturalness_ok
        ok = checks.ok(bounds)
        if as_json:
            def finite(v):
                return v if v is None or math.isfinite(v) else None

            report = {"run": str(run_dir), "frames": checks.frames, "fps": checks.fps, "bounds": bounds, "ok": ok,
                      "quality_ok": quality_ok, "naturalness_ok": natural_ok,
                      "quality": {n: {"value": finite(f["worst"]), "bound": f["bound"], "ok": f["ok"]}
                                  for n, f in quality.items()},
                      "naturalness": natural}
            typer.echo(json.dumps(report, indent=1))
        else:
            console.print(_quality_table(quality, f"motion quality of {for_console(run_dir)} ({checks.frames} frames)"))
            console.print(_naturalness_table(natural, "naturalness"))
        if not ok:
            raise typer.Exit(1)

    @app.command("synthesize")
    def synthesize_cmd(
        plan_dir: Path = typer.Argument(..., help="Folder with plan.json and scene.json (or the plan.json)."),
        generator: str = typer.Option("procedural", "--generator", help="Motion generator (hoigen.synthesis registry)."),
        out: Path | None = typer.Option(None, "-o", "--out", help="Motion file (default PLAN_DIR/motion.npz)."),
        scene: Path | None = typer.Option(None, "--scene", help="Scene file (default PLAN_DIR/scene.json)."),
        seed: int = seed_option("Seed of the walking style and speed variations."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing motion file."),
        stages: str | None = stages_option(),
    ) -> None:
        """Turn a plan into human, finger and object motion (motion.npz)."""
        from hoigen.io.motion import load_motion
        from hoigen.synthesis import synthesize

        with console.status("synthesizing…"):
            path = synthesize(plan_dir, generator=generator, out=out, seed=seed, force=force, scene_path=scene,
                              options=generator_options(stages))
        motion = load_motion(path)
        steps = sum(1 for s in motion.segments if s.get("kind") == "interaction")
        took = motion.meta.get("timings", {}).get("total_s")
        console.print(f"wrote {for_console(path)}: {motion.num_frames} frames ({motion.duration_s:.1f} s), {steps} interaction"
                      f"{'s' if steps != 1 else ''}, {for_console(generator)} generator"
                      + (f", {took:.1f} s" if isinstance(took, (int, float)) else ""), highlight=False)

    data_app = _data_group(app)

    @data_app.command("synth")
    def synth_cmd(
        out: Path = typer.Option(..., "--out", help="Corpus folder."),
        sequences: int = typer.Option(200, "--sequences", help="Number of sequences (interactions and walks)."),
        seed: int = seed_option("Base seed; sequence i uses (seed, i)."),
        workers: int = typer.Option(1, "--workers", help="Worker processes."),
        force: bool = typer.Option(False, "--force", help="Replace a corpus made with another seed."),
    ) -> None:
        """Generate the procedural corpus: interactions, walks and finger clips, plus index.json."""
        import json
        import time

        from hoigen.data.synth import synth_corpus

        t0 = time.perf_counter()
        with _progress("synthesizing") as bar:
            task = bar.add_task("synth", total=sequences)
            path = synth_corpus(out, sequences, seed=seed, workers=workers, force=force,
                                progress=lambda done, total: bar.update(task, completed=done))
        index = json.loads(path.read_text(encoding="utf-8"))
        kinds: dict[str, int] = {}
        for e in index["sequences"]:
            kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
        motion_s = sum(e["duration_s"] for e in index["sequences"] if e["kind"] in ("interaction", "locomotion"))
        console.print(f"wrote {for_console(path)}: " + ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))
                      + f"; {motion_s / 60:.1f} min of motion in {time.perf_counter() - t0:.1f} s", highlight=False)

    @data_app.command("stats")
    def stats_cmd(
        corpus: Path = typer.Argument(..., help="Corpus folder (with index.json)."),
        sample: int = typer.Option(20, "--sample", help="Check the quality bounds on this many sequences (0: none)."),
        all_: bool = typer.Option(False, "--all", help="Check the quality bounds on every sequence."),
        as_json: bool = typer.Option(False, "--json", help="Print the figures as JSON."),
    ) -> None:
        """Counts, durations, contact ratios, quality and naturalness figures (against the bounds) of a corpus."""
        import json

        from rich.table import Table

        from hoigen.data.stats import corpus_stats

        with _progress("checking quality") as bar:
            task = bar.add_task("q", total=None)
            stats = corpus_stats(corpus, quality=all_ or sample > 0, limit=None if all_ else sample,
                                 progress=lambda d, n: bar.update(task, completed=d, total=n))
        if as_json:
            console.print_json(json.dumps(stats))
            return
        console.print(f"[bold]{for_console(stats['folder'])}[/] seed {for_console(stats['seed'])}: {stats['sequences']} sequences, "
                      f"{stats['files']} files", highlight=False)
        t = Table("kind", "files", "total s", "mean s", "min s", "max s")
        for kind, n in stats["kinds"].items():
            d = stats["duration_s"][kind]
            t.add_row(kind, str(n), f"{d['total']:.1f}", f"{d['mean']:.2f}", f"{d['min']:.2f}", f"{d['max']:.2f}")
        console.print(t)
        console.print("objects: " + ", ".join(f"{c} {n}" for c, n in stats["categories"].items()), highlight=False)
        cr = stats["contact_ratio"]
        console.print(f"contact ratio: hands {cr['hands']:.2f}, feet {cr['feet']:.2f} of frames", highlight=False)
        if "quality" in stats:
            console.print(_quality_table(stats["quality"], f"quality over {stats['quality_sequences']} sequences"))
            for bad in stats["failing"]:
                console.print(f"[red]{for_console(bad['id'])}[/] breaks {', '.join(bad['bounds'])}", highlight=False)
        if "naturalness" in stats:
            console.print(_naturalness_stats_table(stats["naturalness"],
                                                   f"naturalness over {stats['quality_sequences']} sequences"))
            for bad in stats["naturalness_failing"]:
                console.print(f"[red]{for_console(bad['id'])}[/] breaks {', '.join(bad['bounds'])}", highlight=False)

    @data_app.command("features")
    def features_cmd(
        corpus: Path = typer.Argument(..., help="Corpus folder (with index.json)."),
        out: Path = typer.Option(None, "--out", help="Cache folder (default: CORPUS/features)."),
        workers: int = typer.Option(1, "--workers", help="Worker processes."),
        text_encoder: str = typer.Option("minilm", "--text-encoder", help="minilm (bundled) or clip."),
        clip_weights: Path = typer.Option(None, "--clip-weights", help="Local CLIP ViT-B/32 weights for clip."),
        force: bool = typer.Option(False, "--force", help="Write into a folder that is not a feature cache."),
    ) -> None:
        """Precompute windows, features, BPS, text embeddings and normalization into one cache folder."""
        from hoigen.data.cache import build_feature_cache

        out = out or corpus / "features"
        with _progress("features") as bar:
            task = bar.add_task("f", total=None)
            m = build_feature_cache(corpus, out, workers=workers, force=force, text_encoder=text_encoder,
                                    clip_weights=None if clip_weights is None else str(clip_weights),
                                    progress=lambda done, total: bar.update(task, completed=done, total=total))
        w = m["windows"]
        parts = [f"{name} {sum(w[name].values())} ({w[name].get('train', 0)} train)" for name in w]
        console.print(f"wrote {for_console(out)}: windows " + ", ".join(parts) + f"; {m['texts']} texts; BPS {m['bps']['entries']} "
                      f"entries ({m['bps']['computed']} computed); {m['bytes'] / 2**20:.1f} MB in "
                      f"{m['seconds']['total']:.1f} s", highlight=False)
