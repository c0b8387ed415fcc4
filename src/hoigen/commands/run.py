"""`hoigen run`: every stage from scene + instruction to motion and previews."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from hoigen.commands.common import (
    console,
    generator_options,
    seed_option,
    stages_option,
)
from hoigen.commands.outputs import parse_size
from hoigen.planner.llm.base import DEFAULT_DEADLINE_S
from hoigen.usertext import for_console


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run(
        scene: Path = typer.Option(..., "--scene", help="scene.json to act in."),
        instruction: str = typer.Option(..., "--instruction", help="What the person should do."),
        out: Path = typer.Option(..., "--out", help="Run folder to write (resumes if it exists)."),
        llm: str = typer.Option("offline", "--llm", help="offline | openai:MODEL | replay:FILE"),
        llm_base_url: str = typer.Option(None, "--llm-base-url", help="OpenAI-compatible server URL."),
        generator: str = typer.Option("procedural", "--generator", help="Motion generator."),
        seed: int = seed_option(),
        render: bool = typer.Option(True, "--render/--no-render", help="Write motion.glb and preview.mp4."),
        fps: int = typer.Option(15, "--fps", help="Preview frame rate."),
        size: str = typer.Option("640x360", "--size", help="Preview size WIDTHxHEIGHT."),
        llm_timeout: float = typer.Option(DEFAULT_DEADLINE_S, "--llm-timeout",
                                          help="Seconds an LLM server may take in all (requests and retries)."),
        force: bool = typer.Option(False, "--force", help="Redo every stage (and replace another run in --out)."),
        stages: str = stages_option(),
    ) -> None:
        """Plan, synthesize and export in one go; stages whose inputs did not change are skipped."""
        from hoigen.run import run_pipeline

        video_size = parse_size(size)
        t0 = time.perf_counter()
        with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                      console=console, transient=False) as progress:
            tasks: dict[str, int] = {}

            def on_stage(name: str, status: str) -> None:
                if status == "start":
                    tasks[name] = progress.add_task(f"{name}", total=1)
                elif status == "done":
                    progress.update(tasks[name], completed=1, description=f"{name} [green]done[/]")
                elif status == "skipped":
                    progress.add_task(f"{name} [dim]skipped (inputs unchanged)[/]", total=1, completed=1)

            result = run_pipeline(
                scene, instruction, out, llm=llm, llm_base_url=llm_base_url, seed=seed,
                generator=generator, render=render, video_fps=fps, video_size=video_size,
                force=force, on_stage=on_stage, llm_timeout_s=llm_timeout, options=generator_options(stages),
            )
        table = Table(title=f"hoigen run → {for_console(out)}")
        table.add_column("stage")
        table.add_column("outputs")
        table.add_column("seconds", justify="right")
        for s in result.stages:
            table.add_row(s.name, ", ".join(s.outputs), "skipped" if s.skipped else f"{s.seconds:.1f}")
        table.add_row("total", "", f"{time.perf_counter() - t0:.1f}")
        console.print(table)
