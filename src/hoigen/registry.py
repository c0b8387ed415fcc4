"""A registry of interchangeable parts selected by name (generators, grasp providers), the way
planner backends are: `register(name, factory)`, `make(name, ...)`, and one clear error naming
the available choices for an unknown name. Built-in entries register themselves on first use,
so importing a registry stays cheap.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Generic, TypeVar

from hoigen.errors import HoigenError

T = TypeVar("T")


class Registry(Generic[T]):
    """Factories of one kind of part by name. kind: how a message calls the part ("generator");
    builtins: name -> "module:attribute" of the built-in factories, imported on first lookup."""

    def __init__(self, kind: str, builtins: dict[str, str]):
        self.kind = kind
        self.factories: dict[str, Callable[..., T]] = {}
        self._builtins = dict(builtins)

    def _load(self) -> None:
        while self._builtins:  # in declared order, so that messages list the default first
            name = next(iter(self._builtins))
            module, _, attr = self._builtins.pop(name).partition(":")
            self.factories.setdefault(name, getattr(importlib.import_module(module), attr))

    def register(self, name: str, factory: Callable[..., T]) -> None:
        """Make `name` selectable; a later registration of the same name replaces the earlier."""
        self._load()
        self.factories[name] = factory

    def names(self) -> tuple[str, ...]:
        self._load()
        return tuple(self.factories)

    def factory(self, name: str) -> Callable[..., T]:
        """The factory registered as `name`; HoigenError naming the available ones otherwise."""
        self._load()
        factory = self.factories.get(name)
        if factory is None:
            raise HoigenError(f"{self.kind} {name!r} is not available; choose one of {', '.join(self.factories)}.")
        return factory

    def make(self, name: str, *args, **kwargs) -> T:
        """The part registered as `name`, built with the arguments; HoigenError for an unknown name."""
        return self.factory(name)(*args, **kwargs)
