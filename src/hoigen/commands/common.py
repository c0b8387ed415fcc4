"""Shared CLI pieces: consoles and small option helpers."""

from __future__ import annotations

from rich.console import Console

console = Console()
console_err = Console(stderr=True)


def stages_option():
    """A --stages option: the diffusion generator's ablation (cnet | cnet+rnet | full)."""
    import typer

    return typer.Option(None, "--stages", help="Diffusion generator stages: cnet | cnet+rnet | full (default full).")


def generator_options(stages: str | None) -> dict:
    """The generator keyword options of the command-line flags that were given."""
    return {} if stages is None else {"stages": stages}


def seed_option(help: str = "Random seed."):
    """A --seed option: a whole number from 0 to conventions.MAX_SEED (a usage error otherwise)."""
    import typer

    from hoigen.conventions import MAX_SEED

    return typer.Option(0, "--seed", min=0, max=MAX_SEED, help=f"{help} (0 to {MAX_SEED})")


def subgroup(app, name: str, help: str):
    """The app's command group `name`, created (with `help`) unless another stage registered it."""
    import typer

    for info in app.registered_groups:
        if info.name == name and info.typer_instance is not None:
            return info.typer_instance
    group = typer.Typer(help=help, no_args_is_help=True)
    app.add_typer(group, name=name)
    return group


def print_error(message: str) -> None:
    """One user-fixable error on stderr: a red "error:" and the message as plain text (never
    markup, never control codes, secrets redacted, long messages cut)."""
    from rich.text import Text

    from hoigen.usertext import plain, shorten_message

    console_err.print(Text.assemble(("error:", "bold red"), " ", shorten_message(plain(message, None))),
                      highlight=False, soft_wrap=True)
