"""`hoigen batch`: many scene + instruction jobs from a JSONL file, one run folder each."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import console, seed_option
from hoigen.usertext import for_console

_STATUS_STYLE = {"ok": "green", "skipped": "dim", "failed": "red"}


def _summary(result):
    """The rich table of a BatchResult: job, status, seconds, bounds met."""
    from rich.table import Table

    table = Table(title=f"hoigen batch → {for_console(result.out_dir)}")
    for col, justify in (("job", "left"), ("status", "left"), ("seconds", "right"), ("bounds met", "left")):
        table.add_column(col, justify=justify)
    for row in result.rows:
        style = _STATUS_STYLE[row.status]
        bounds = for_console(row.bounds) if row.bounds != "yes" else "[green]yes[/]"
        table.add_row(for_console(row.job), f"[{style}]{row.status}[/]", f"{row.seconds:.1f}", bounds)
    table.add_row("total", "", f"{result.seconds:.1f}", "")
    return table


def register(app: typer.Typer) -> None:
    @app.command("batch")
    def batch(
        jobs: Path = typer.Argument(..., help="JSONL file: one {\"scene\", \"instruction\"[, \"name\", \"seed\", "
                                              "\"generator\", \"llm\"]} object per line."),
        out: Path = typer.Option(..., "--out", help="Batch folder: one run folder per job and batch.json."),
        workers: int = typer.Option(None, "--workers", min=1, help="Jobs run at once, each in its own process "
                                    "(default 1); with --ray, the most tasks at once (default: the cluster's CPUs)."),
        ray: str = typer.Option(None, "--ray", metavar="auto|ADDRESS",
                                help="Run each job as a task on a Ray cluster: auto (RAY_ADDRESS, or the cluster "
                                     "`ray start` began on this machine) or the head's HOST:PORT. --out must be "
                                     "on a file system every node shares. Needs pip install 'hoigen\\[ray]'."),
        generator: str = typer.Option("procedural", "--generator", help="Motion generator of jobs without one."),
        llm: str = typer.Option("offline", "--llm", help="Planner of jobs without one: offline | openai:MODEL | "
                                                         "replay:FILE"),
        llm_base_url: str = typer.Option(None, "--llm-base-url", help="OpenAI-compatible server URL."),
        seed: int = seed_option("Seed of jobs without one."),
        render: bool = typer.Option(True, "--render/--no-render", help="Write motion.glb and preview.mp4 per job."),
        force: bool = typer.Option(False, "--force", help="Redo every job (and replace other runs in their folders)."),
    ) -> None:
        """Run every job of a JSONL file (plan, synthesize, exports) into --out/NAME; finished jobs
        are skipped, a failed job never stops the others; exit 1 if one failed."""
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        from hoigen.batch import run_batch

        bar = Progress(TextColumn("jobs"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                       TextColumn("{task.description}"), console=console, transient=True)
        task = bar.add_task("", total=None)

        def progress(row, done: int, total: int) -> None:
            if row is None:  # the jobs are checked: a bad jobs file prints its error alone
                bar.start()
            last = "" if row is None else f"{for_console(row.job)} {row.status}"
            bar.update(task, completed=done, total=total, description=last)

        try:
            result = run_batch(jobs, out, workers=workers, ray=ray, generator=generator, llm=llm, llm_base_url=llm_base_url,
                               seed=seed, render=render, force=force, progress=progress)
        finally:
            if bar.live.is_started:
                bar.stop()
        console.print(_summary(result))
        for row in result.failed:
            console.print(f"[red]{for_console(row.job)}[/] failed: {for_console(row.error, None)}", highlight=False)
        console.print(f"ran on {for_console(result.ran_on)}; wrote {for_console(result.path)}", highlight=False)
        if result.failed:
            raise typer.Exit(1)
