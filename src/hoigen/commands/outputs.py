"""`hoigen export`, `hoigen render` and `hoigen view`: GLB, MP4 preview and browser viewer of a run."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import console
from hoigen.usertext import for_console

GLB_SUFFIXES = (".glb",)


def parse_size(text: str) -> tuple[int, int]:
    """'640x360' -> (640, 360); HoigenError for anything that is not WIDTHxHEIGHT."""
    from hoigen.errors import HoigenError
    from hoigen.usertext import plain

    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise HoigenError(f"--size {plain(text, 40)!r} must look like 640x360 (width x height in pixels).") from None
    return width, height


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        source: Path = typer.Argument(..., help="Run folder or motion.npz."),
        out: Path = typer.Option(..., "-o", "--out", help="GLB file to write."),
        tracked: bool = typer.Option(False, "--tracked", help="Export tracked.npz instead of motion.npz."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
    ) -> None:
        """Write the motion, the scene's objects and the floor as an animated GLB (y-up, 30 fps)."""
        from hoigen.io.atomic import check_writable
        from hoigen.io.gltf import export_glb
        from hoigen.io.rundir import load_run

        check_writable(out, force, suffixes=GLB_SUFFIXES)
        run = load_run(source)
        motion = run.pick(tracked)
        export_glb(motion, run.body, run.scene, out, force=force)
        console.print(f"wrote {for_console(out)} ({motion.num_frames} frames, {motion.duration_s:.1f} s)")

    @app.command("render")
    def render(
        source: Path = typer.Argument(..., help="Run folder or motion.npz."),
        out: Path = typer.Option(..., "-o", "--out", help="MP4 file to write."),
        fps: int = typer.Option(15, "--fps", help="Video frame rate (1-30)."),
        size: str = typer.Option("640x360", "--size", help="Video size WIDTHxHEIGHT (even numbers)."),
        tracked: bool = typer.Option(False, "--tracked", help="Render tracked.npz instead of motion.npz."),
        side_by_side: bool = typer.Option(False, "--side-by-side",
                                          help="With --tracked: the reference (left) beside the simulation (right)."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
    ) -> None:
        """Render an MP4 preview: body capsules, objects, floor; hands red and feet green in contact."""
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        from hoigen.io.atomic import check_writable
        from hoigen.io.rundir import load_run
        from hoigen.io.video import VIDEO_SUFFIXES, check_video_options, render_video

        video_size = check_video_options(fps, parse_size(size))
        check_writable(out, force, suffixes=VIDEO_SUFFIXES)
        run = load_run(source)
        motion = run.pick(tracked)
        if side_by_side and not tracked:
            raise typer.BadParameter("--side-by-side shows the tracked motion beside the reference; add --tracked.")
        with Progress(TextColumn("rendering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                      console=console, transient=True) as progress:
            task = progress.add_task("render", total=None)

            def on_frame(done: int, total: int) -> None:
                progress.update(task, completed=done, total=total)

            if side_by_side:
                from hoigen.io.rundir import reference_clip
                from hoigen.io.video import render_side_by_side

                render_side_by_side(reference_clip(run.motion, motion), motion, run.body, run.scene, out, fps=fps,
                                    size=video_size, force=force, progress=on_frame)
            else:
                render_video(motion, run.body, run.scene, out, fps=fps, size=video_size, force=force,
                             progress=on_frame)
        console.print(f"wrote {for_console(out)} ({video_size[0]}x{video_size[1]}, {fps} fps)")

    @app.command("view")
    def view(
        source: Path = typer.Argument(..., help="Run folder or motion.npz."),
        port: int = typer.Option(8080, "--port", min=0, max=65535, help="Port to serve on (the next free one if busy)."),
        host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on (0.0.0.0: all)."),
    ) -> None:
        """Open an interactive 3D viewer in the browser: play, scrub, tracked vs kinematic, paths."""
        from hoigen.io.viewer import build_viewer

        app_ = build_viewer(source, port=port, host=host)
        console.print(f"hoigen viewer at [bold]{for_console(app_.url)}[/] (Ctrl-C to stop)")
        app_.serve_forever()
