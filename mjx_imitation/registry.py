"""Named entries at the extension points: similarity kinds, step rules, demonstrator motions.

A :class:`Registry` maps a name to one record (a frozen dataclass with a ``name`` field) and keeps
registration order, which is the order every list built from it follows (metrics fields, report
columns, help texts). The packaged entries are registered where they are defined; a user adds one
with an explicit call and takes it out again::

    from mjx_imitation import similarity
    with similarity.KINDS.registered(my_kind):   # unregistered on leaving the block
        train.train(cfg, out)

``register`` / ``unregister`` are the same without the block. Readers look the registry up when
they run, never at import, so an entry counts from its registration to its removal and nothing
outlives it.
"""

from __future__ import annotations

import contextlib
import re
from typing import Generic, Iterator, TypeVar

from mjx_imitation.errors import MjxImitationError

NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")

T = TypeVar("T")


class RegistryError(MjxImitationError, ValueError):
    """A registration that cannot be made (a bad or taken name) or a lookup of an unknown name."""


class Registry(Generic[T]):
    """Records by name, in registration order.

    what: what the entries are, for messages ("similarity kind"). entries: the packaged ones.
    A name is lower-case letters, digits and underscores, starting with a letter (it becomes part
    of metrics field names and config values).
    """

    def __init__(self, what: str, entries=()):
        self.what = what
        self._entries: dict[str, T] = {}
        for entry in entries:
            self.register(entry)

    def register(self, entry: T) -> T:
        """Add ``entry`` under ``entry.name``; returns it. RegistryError if the name is taken or
        not a valid name."""
        name = getattr(entry, "name", None)
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise RegistryError(f"{self.what} name {name!r}: expected lower-case letters, digits and "
                                "underscores, starting with a letter")
        if name in self._entries:
            raise RegistryError(f"{self.what} {name!r} is already registered")
        self._entries[name] = entry
        return entry

    def unregister(self, name: str) -> T:
        """Remove the entry ``name``; returns it. RegistryError if there is none."""
        if name not in self._entries:
            raise RegistryError(f"no {self.what} {name!r} is registered")
        return self._entries.pop(name)

    @contextlib.contextmanager
    def registered(self, entry: T) -> Iterator[T]:
        """``register(entry)`` for the duration of a ``with`` block, unregistered on leaving it."""
        self.register(entry)
        try:
            yield entry
        finally:
            self.unregister(entry.name)

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def __getitem__(self, name: str) -> T:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise RegistryError(f"unknown {self.what} {name!r} (registered: "
                                f"{', '.join(self._entries)})") from None

    def get(self, name: str, default=None):
        return self._entries.get(name, default)

    def __contains__(self, name) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[T]:
        return iter(tuple(self._entries.values()))

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._entries)})"
