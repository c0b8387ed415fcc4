"""`hoigen eval interaction` and `hoigen eval navigation`: the paper's interaction and navigation
tables on a corpus's held-out windows, the paper's rows above ours (hoigen.metrics.tables)."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import console, seed_option, subgroup
from hoigen.usertext import for_console


def _run_table(kind: str, data: Path, split: str, generator: str | None, limit: int | None,
               seed: int, out: Path | None, force: bool, model: Path | None = None,
               more_models: dict | None = None, workers: int = 1) -> None:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from hoigen.errors import HoigenError
    from hoigen.io.atomic import check_writable
    from hoigen.metrics.tables import (
        INTERACTION_ROWS,
        NAVIGATION_ROWS,
        ROW_MAKERS,
        evaluate_table,
        markdown,
        write_outputs,
    )

    splits = tuple(s.strip() for s in split.split(",") if s.strip())
    if not splits:
        raise HoigenError("--split is empty; give one or more of test, test_unseen, val, train (comma-separated).")
    rows = None
    if generator:
        rows = tuple(g.strip() for g in generator.split(",") if g.strip())
        known = ROW_MAKERS.names()
        bad = [g for g in rows if g not in known]
        if bad:
            raise HoigenError(f"--generator {bad[0]!r} is not a table row; choose from {', '.join(known)}.")
    if model is not None:
        from hoigen.interaction.evaluation import TABLE_MODELS, use_models

        use_models(**{TABLE_MODELS[kind]: model})
    if more_models:
        from hoigen.interaction.evaluation import use_models

        use_models(**more_models)
    if out is not None:  # refuse before the work, not after
        from hoigen.metrics.windows import INTERACTION_COLUMNS, NAVIGATION_COLUMNS

        columns = INTERACTION_COLUMNS if kind == "interaction" else NAVIGATION_COLUMNS
        for name in (f"{kind}.json", f"{kind}.md", *(f"{kind}_{k}.png" for k, *_ in columns)):
            check_writable(out / name, force)
    with Progress(TextColumn("held-out sequences"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("eval", total=None)
        result = evaluate_table(data, kind, splits=splits,
                                rows=rows or (INTERACTION_ROWS if kind == "interaction" else NAVIGATION_ROWS),
                                limit=limit, seed=seed, workers=workers,
                                progress=lambda d, n, _id: bar.update(task, completed=d, total=n))
    console.print(markdown(result), markup=False, highlight=False, soft_wrap=True)
    console.print(f"{sum(len(v) for v in result.sequences.values())} held-out sequences in {result.seconds:.1f} s",
                  highlight=False)
    if out is not None:
        paths = write_outputs(result, out, force=force)
        console.print(f"wrote {for_console(paths[0])}, {for_console(paths[1])} and {len(paths) - 2} plots in "
                      f"{for_console(out)}", highlight=False)


def register(app: typer.Typer) -> None:
    eval_app = subgroup(app, "eval", "Evaluate a stage against the paper's metrics.")

    @eval_app.command("interaction")
    def eval_interaction(
        data: Path = typer.Option(..., "--data", help="Corpus folder (written by `hoigen data synth`)."),
        split: str = typer.Option("test,test_unseen", "--split",
                                  help="Held-out split(s), comma-separated (test_unseen: unseen objects)."),
        generator: str | None = typer.Option(
            None, "--generator", help="Rows, comma-separated (default: ground-truth, procedural, "
                                      "procedural-aligned, CNet, C+RNet, C+R+FNet)."),
        limit: int | None = typer.Option(None, "--limit", min=1, help="At most this many sequences per split."),
        seed: int = seed_option("Seed of the re-runs' free choices."),
        out: Path | None = typer.Option(None, "--out", help="Folder for interaction.json/.md and the plots."),
        force: bool = typer.Option(False, "--force", help="Overwrite the files in --out."),
        model: Path | None = typer.Option(None, "--model", help="CoarseNet checkpoint folder for the CNet, "
                                                                "C+RNet and C+R+FNet rows (default: the shipped one)."),
        refine_model: Path | None = typer.Option(None, "--refine-model", help="RefineNet checkpoint folder for "
                                                                              "the C+RNet and C+R+FNet rows."),
        finger_model: Path | None = typer.Option(None, "--finger-model", help="FingerNet checkpoint folder for "
                                                                              "the C+R+FNet row."),
        workers: int = typer.Option(1, "--workers", min=1, help="Processes, one held-out sequence each at a time."),
    ) -> None:
        """The paper's interaction table (T_xy ... O_obj, plus unheld-object frames and floor /
        support depth) on the corpus's held-out interaction windows."""
        _run_table("interaction", data, split, generator, limit, seed, out, force, model,
                   {"refine": refine_model, "finger": finger_model}, workers)

    @eval_app.command("navigation")
    def eval_navigation(
        data: Path = typer.Option(..., "--data", help="Corpus folder (written by `hoigen data synth`)."),
        split: str = typer.Option("test", "--split", help="Held-out split(s), comma-separated."),
        generator: str | None = typer.Option(
            None, "--generator", help="Rows, comma-separated (default: ground-truth, procedural, "
                                      "procedural-aligned, navigation)."),
        limit: int | None = typer.Option(None, "--limit", min=1, help="At most this many sequences per split."),
        seed: int = seed_option("Seed of the re-runs' free choices."),
        out: Path | None = typer.Option(None, "--out", help="Folder for navigation.json/.md and the plots."),
        force: bool = typer.Option(False, "--force", help="Overwrite the files in --out."),
        model: Path | None = typer.Option(None, "--model", help="Navigation checkpoint folder (default: the "
                                                                "shipped one)."),
        workers: int = typer.Option(1, "--workers", min=1, help="Processes, one held-out sequence each at a time."),
    ) -> None:
        """The paper's navigation table (T_xy, H_feet, FS, MPJPE) on the corpus's held-out walks."""
        _run_table("navigation", data, split, generator, limit, seed, out, force, model, workers=workers)
