"""Shared CLI pieces: consoles and small option helpers."""

from __future__ import annotations

from rich.console import Console

console = Console()
console_err = Console(stderr=True)
