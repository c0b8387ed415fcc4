"""The `hoigen` command: one thin typer app; each stage registers its commands from hoigen.commands."""

from __future__ import annotations

import os
import sys

# Headless rendering by default (MuJoCo reads this when it first loads its GL backend).
os.environ.setdefault("MUJOCO_GL", "egl")

import typer  # noqa: E402

from hoigen.commands import register_all  # noqa: E402
from hoigen.commands.common import console_err  # noqa: E402
from hoigen.errors import HoigenError  # noqa: E402

app = typer.Typer(
    name="hoigen",
    help="Human-object interaction motion from human-level instructions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
register_all(app)


def main() -> None:
    """Entry point: run the app; a user-fixable error is one red sentence and exit code 2."""
    try:
        code = app(standalone_mode=False)  # non-standalone click returns typer.Exit's code
        if isinstance(code, int) and code:
            sys.exit(code)
    except HoigenError as err:
        console_err.print(f"[bold red]error:[/] {err}", highlight=False)
        sys.exit(2)
    except typer.Abort:
        console_err.print("aborted.")
        sys.exit(130)
    except KeyboardInterrupt:
        console_err.print("interrupted.")
        sys.exit(130)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", None)
        if code is None:
            code = getattr(exc, "code", 0)
        sys.exit(code or 0)
    except Exception as exc:  # click usage errors come through here in non-standalone mode
        import click

        if isinstance(exc, click.ClickException):
            exc.show()
            sys.exit(exc.exit_code)
        raise


if __name__ == "__main__":
    main()
