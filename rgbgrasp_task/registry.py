"""The one registry type: names to factories, as Gymnasium registers environments.

Every registry of the project (grasp detectors, reconstructors, methods, trajectories) is a
`Registry`. An entry is a factory (a callable taking keyword arguments) or a lazy
"module:attribute" string that is imported on first use, so listing a registry imports nothing
heavy. `resolve_entry_point` also turns a user's `module:attr` (a command-line option) into the
object it names.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Generic, TypeVar

T = TypeVar("T")


def resolve_entry_point(spec: str) -> Any:
    """The object that `"package.module:attribute"` names (the attribute may be dotted). The
    module is looked for on `sys.path`, then in the working directory, as `python -m` would
    find it there: a console script's path does not hold the working directory.

    Raises ValueError naming the problem when the spec is malformed, the module does not import
    or the attribute is missing.
    """
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"{spec!r} is not a 'module:attribute' entry point")
    try:
        obj: Any = _import_module(module_name)
    except ImportError as error:
        raise ValueError(f"entry point {spec!r}: cannot import {module_name!r}: {error}") from error
    for part in attribute.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(
                f"entry point {spec!r}: {module_name!r} has no {attribute!r}"
            ) from None
    return obj


def _import_module(module_name: str) -> Any:
    """`importlib.import_module`, retried with the working directory on `sys.path` when the
    module's top-level package is not found elsewhere but lies there."""
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        top = module_name.partition(".")[0]
        cwd = os.getcwd()
        here = Path(cwd, f"{top}.py").is_file() or Path(cwd, top).is_dir()
        if error.name != top or not here or cwd in sys.path:
            raise
        sys.path.append(cwd)
        return importlib.import_module(module_name)


def short_name(name_or_entry_point: str) -> str:
    """What records call a part: a name as it is, an entry point by its last attribute
    ("my_pkg.detectors:nets.Top" -> "Top")."""
    if not is_entry_point(name_or_entry_point):
        return name_or_entry_point
    return name_or_entry_point.partition(":")[2].split(".")[-1] or name_or_entry_point


def is_entry_point(text: str) -> bool:
    """Whether `text` looks like a "module:attribute" entry point rather than a name."""
    return isinstance(text, str) and ":" in text


class Registry(Generic[T]):
    """Named entries of one kind (`kind` is used in error messages: "grasp detector")."""

    def __init__(
        self, kind: str, entries: dict[str, Any] | None = None, *, factories: bool = True
    ) -> None:
        self.kind = kind
        self.factories = factories
        """Whether entries are factories (then an entry that is neither callable nor a
        "module:attribute" string is refused), or records (a method recipe)."""
        self._entries: dict[str, Any] = {}
        for name, entry in (entries or {}).items():
            self.register(name, entry)

    def register(self, name: str, entry: Any, *, overwrite: bool = False) -> None:
        """Add `entry` (a factory, an object, or a "module:attribute" string) under `name`.

        Raises ValueError if `name` is taken and `overwrite` is False.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if ":" in name:
            raise ValueError(f"a {self.kind} name cannot hold ':' (it marks an entry point)")
        if isinstance(entry, str) and not is_entry_point(entry):
            raise TypeError(f"a {self.kind} given as text must be a 'module:attribute' string")
        if self.factories and not (callable(entry) or isinstance(entry, str)):
            raise TypeError(
                f"a {self.kind} factory must be callable or a 'module:attribute' string, "
                f"got {type(entry).__name__}"
            )
        if name in self._entries and not overwrite:
            raise ValueError(f"a {self.kind} named {name!r} is already registered")
        self._entries[name] = entry

    def unregister(self, name: str) -> None:
        """Remove `name` (KeyError naming the registered entries if absent)."""
        self._check(name)
        del self._entries[name]

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> T:
        """The entry registered as `name`, its entry point imported if it was lazy."""
        self._check(name)
        entry = self._entries[name]
        if isinstance(entry, str):
            entry = resolve_entry_point(entry)
            self._entries[name] = entry
        return entry

    def get_or_import(self, name_or_entry_point: str) -> T:
        """A registered name, or else a "module:attribute" entry point resolved directly."""
        if is_entry_point(name_or_entry_point):
            return resolve_entry_point(name_or_entry_point)
        return self.get(name_or_entry_point)

    def make(self, name_or_entry_point: str, **kwargs: Any) -> Any:
        """Call the factory registered as `name` (or named by an entry point) with `kwargs`."""
        factory: Callable[..., Any] = self.get_or_import(name_or_entry_point)  # type: ignore[assignment]
        if not callable(factory):
            raise TypeError(f"the {self.kind} {name_or_entry_point!r} is not callable")
        return factory(**kwargs)

    def _check(self, name: str) -> None:
        if name not in self._entries:
            raise KeyError(
                f"no {self.kind} named {name!r}; registered: {', '.join(self.names()) or 'none'}"
            )
