"""The `hoigen` command: one thin typer app; each stage registers its commands from hoigen.commands."""

from __future__ import annotations

import os
import sys

# Headless rendering by default (MuJoCo reads this when it first loads its GL backend).
os.environ.setdefault("MUJOCO_GL", "egl")

import typer  # noqa: E402

from hoigen.commands import register_all  # noqa: E402
from hoigen.commands.common import console_err, print_error  # noqa: E402
from hoigen.errors import HoigenError  # noqa: E402

USAGE_EXIT_CODE = 2  # a user-fixable error: bad input, bad option, unknown command
INTERRUPT_EXIT_CODE = 130

app = typer.Typer(
    name="hoigen",
    help="Human-object interaction motion from human-level instructions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
register_all(app)


def _click_errors() -> tuple[type, ...]:
    """click's ClickException and typer's vendored copy of it (typer raises its own)."""
    import click

    vendored = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")
    return tuple({click.ClickException, vendored})


def _usage_sentence(exc) -> str:
    """A click/typer usage error as one sentence that says where to read the usage."""
    ctx = getattr(exc, "ctx", None)
    command = getattr(ctx, "command_path", None) or "hoigen"
    message = " ".join(str(exc.format_message()).split()).rstrip(".")
    return f"{message}; see `{command} --help`."


def run(argv: list[str] | None = None) -> int:
    """Run the app on `argv` (default sys.argv[1:]) and return the exit code: 2 with one red
    sentence for anything the user can fix, 130 when interrupted."""
    try:
        code = app(args=argv, prog_name="hoigen", standalone_mode=False)
        return code if isinstance(code, int) else 0  # non-standalone click returns typer.Exit's code
    except HoigenError as err:
        print_error(str(err))
        return USAGE_EXIT_CODE
    except typer.Abort:
        console_err.print("aborted.")
        return INTERRUPT_EXIT_CODE
    except KeyboardInterrupt:
        console_err.print("interrupted.")
        return INTERRUPT_EXIT_CODE
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", None)
        if code is None:
            code = getattr(exc, "code", 0)
        return code if isinstance(code, int) else 0
    except _click_errors() as exc:  # usage errors come through here in non-standalone mode
        if str(exc.format_message()).strip():  # empty: a group without a command, help shown
            print_error(_usage_sentence(exc))
        return USAGE_EXIT_CODE


def main() -> None:
    """Entry point of the `hoigen` script."""
    sys.exit(run())


if __name__ == "__main__":
    main()
