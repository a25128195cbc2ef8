"""Name → implementation registries, one per pipeline stage.

The same names are used by CLI flags (``--detector threshold-cc``), the GUI's
algorithm menus and the settings file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from openmocap_studio.errors import InputError

T = TypeVar("T")


class Registry(Generic[T]):
    """Implementations of one stage, by name, in registration order.

    ``load`` (optional) imports the modules that register the implementations; it
    runs on the first lookup, so that importing the registry itself stays light.
    """

    def __init__(self, stage: str, load: Callable[[], object] | None = None) -> None:
        self.stage = stage
        self._items: dict[str, type[T]] = {}
        self._load = load

    def _loaded(self) -> dict[str, type[T]]:
        load, self._load = self._load, None  # cleared first: the imports look names up too
        if load is not None:
            try:
                load()
            except BaseException:
                self._load = load
                raise
        return self._items

    def register(self, name: str) -> Callable[[type[T]], type[T]]:
        """Class decorator: ``@DETECTORS.register("threshold-cc")``; sets ``cls.name``."""

        def decorate(cls: type[T]) -> type[T]:
            if name in self._items and self._items[name] is not cls:
                raise ValueError(f"{self.stage} {name!r} is registered twice")
            cls.name = name  # type: ignore[attr-defined]
            self._items[name] = cls
            return cls

        return decorate

    def get(self, name: str) -> type[T]:
        """The class registered as ``name``; InputError listing the choices otherwise."""
        try:
            return self._loaded()[name]
        except KeyError:
            raise InputError(
                f"unknown {self.stage} {name!r} (choose from {', '.join(self.names)})",
                f"--{self.stage}",
            ) from None

    def create(self, name: str, *args: object, **kwargs: object) -> T:
        return self.get(name)(*args, **kwargs)

    @property
    def names(self) -> list[str]:
        return list(self._loaded())

    def __contains__(self, name: object) -> bool:
        return name in self._loaded()

    def __iter__(self) -> Iterator[str]:
        return iter(self._loaded())
