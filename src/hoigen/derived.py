"""Expensive data computed from one object alone, kept on that object (trimesh's way) rather
than in module-level caches: it lives exactly as long as the object does."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

_T = TypeVar("_T")


class Derived:
    """Mixin: `obj.derived(key, build)` computes `build()` on first use and keeps it on `obj`.
    Pickled copies leave it behind (see BodyModel.__getstate__)."""

    def derived(self, key, build: Callable[[], _T]) -> _T:
        cache = self.__dict__.setdefault("_derived", {})
        if key not in cache:
            cache[key] = build()
        return cache[key]
