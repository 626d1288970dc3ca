"""Registries of the file format's type names (docs/experiments.md, docs/architecture.md).

Each name a file may give for a task ``type``, a constraint ``type``, a
``--gains`` provider or a target kind is one entry of one :class:`Registry`:
the entry reads its table, builds its object and carries the one-line summary
that the docs' tables and the command line's help show. Adding a task type,
a constraint, a gain provider or a target kind is adding one entry
(:mod:`pinodual.study.spec.tasks`, ``constraints``, ``gains``, ``targets``);
the file format, the CLI's choices and the docs' tables follow, and
``tests/test_study_spec.py`` checks that the docs list every entry.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from pinodual._validate import shown
from pinodual.exceptions import ConfigError, OptionError

__all__ = ["Kind", "Registry"]


@dataclass(frozen=True)
class Kind:
    """One type name of the file format.

    Attributes:
        name: The name as a file gives it (``"frame"``, ``"joint-velocity"``,
            ``"nipid"``, ``"csv"`` ...).
        summary: One line saying what it is, for the docs and the CLI's help.

    """

    name: str
    summary: str


KindT = TypeVar("KindT", bound=Kind)


class Registry(Generic[KindT]):
    """The entries of one type name of the file format, in the order they were added.

    Args:
        what: What the names name, for messages (``"task type"``).

    """

    def __init__(self, what: str) -> None:
        self.what = what
        self._kinds: dict[str, KindT] = {}

    def add(self, kind: KindT) -> KindT:
        """Register ``kind`` under its name and return it.

        Raises:
            OptionError: The name is already registered.

        """
        if kind.name in self._kinds:
            raise OptionError(f"{self.what} {kind.name!r} is already registered")
        self._kinds[kind.name] = kind
        return kind

    def remove(self, name: str) -> KindT:
        """Unregister ``name`` and return its entry.

        Raises:
            OptionError: ``name`` is not registered.

        """
        if name not in self._kinds:
            raise OptionError(f"no {self.what} {name!r} is registered; registered: "
                              f"{', '.join(self._kinds)}")
        return self._kinds.pop(name)

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._kinds)

    def choose(self, value: Any, key: str, src: str) -> KindT:
        """The entry a file names at ``key``.

        Raises:
            ConfigError: ``value`` is not a registered name (the message lists them).

        """
        if not isinstance(value, str) or value not in self._kinds:
            raise ConfigError(f"must be one of {', '.join(self._kinds)}, got {shown(value)}",
                              src, key)
        return self._kinds[value]

    def __getitem__(self, name: str) -> KindT:
        return self._kinds[name]

    def __contains__(self, name: object) -> bool:
        return name in self._kinds

    def __iter__(self) -> Iterator[KindT]:
        return iter(self._kinds.values())

    def __len__(self) -> int:
        return len(self._kinds)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._kinds)})"
