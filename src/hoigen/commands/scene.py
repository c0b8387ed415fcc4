"""`hoigen scene check|show` and `hoigen catalog`."""

from __future__ import annotations

from pathlib import Path

import typer

from hoigen.commands.common import console
from hoigen.usertext import for_console


def register(app: typer.Typer) -> None:
    scene_app = typer.Typer(help="Validate and look at scene files.", no_args_is_help=True)

    @scene_app.command("check")
    def check(scene: Path = typer.Argument(..., help="scene.json to validate.")) -> None:
        """Validate a scene and print its objects, sizes and static flags."""
        from hoigen.scene import load_scene
        from hoigen.scene.check import scene_table

        loaded = load_scene(scene)
        console.print(scene_table(loaded))
        console.print(f"[green]ok[/]: {for_console(scene)} is a valid scene with {len(loaded.objects)} objects.")

    @scene_app.command("show")
    def show(
        scene: Path = typer.Argument(..., help="scene.json to draw."),
        out: Path = typer.Option(..., "-o", "--out", help="PNG to write."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing picture."),
    ) -> None:
        """Draw a top-down picture: room, footprints, front arrows, human start."""
        from hoigen.io.atomic import check_writable
        from hoigen.scene import load_scene
        from hoigen.scene.render import draw_scene

        check_writable(out, force, suffixes=(".png",))
        loaded = load_scene(scene)
        draw_scene(loaded, out, force=force)
        console.print(f"wrote {for_console(out)}")

    app.add_typer(scene_app, name="scene")

    @app.command("catalog")
    def catalog() -> None:
        """List the object categories with their default sizes, masses and support tops."""
        from hoigen.scene.check import catalog_table

        console.print(catalog_table())
