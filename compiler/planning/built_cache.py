"""A process-wide cache of built NLPs, least recently used out first."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

T = TypeVar("T")


class BuiltCache(Generic[T]):
    """At most ``size`` built values by key; `get` builds a missing one."""

    def __init__(self, size: int):
        self.size = size
        self.built: OrderedDict[Hashable, T] = OrderedDict()

    def get(self, key: Hashable, build: Callable[[], T]) -> tuple[T, bool]:
        """The value of ``key`` (built by ``build`` when missing), and whether it was built
        now."""
        value = self.built.get(key)
        if value is not None:
            self.built.move_to_end(key)
            return value, False
        if len(self.built) >= self.size:
            self.built.popitem(last=False)
        value = self.built[key] = build()
        return value, True
