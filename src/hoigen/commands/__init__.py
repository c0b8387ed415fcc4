"""CLI command groups, one module per stage; `register_all` adds those that exist to the app."""

from __future__ import annotations

import importlib

import typer

# (module, attribute) pairs; each module defines `register(app)`. Stages add themselves here.
_COMMAND_MODULES = (
    "hoigen.commands.scene",
    "hoigen.commands.plan",
    "hoigen.commands.motion",
    "hoigen.commands.outputs",
    "hoigen.commands.run",
    "hoigen.commands.batch",
    "hoigen.commands.grasp",
    "hoigen.commands.track",
    "hoigen.commands.evaluate",
    "hoigen.commands.train",
)


def register_all(app: typer.Typer) -> None:
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(app)
