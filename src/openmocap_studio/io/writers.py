"""Pick an output writer by file extension (``-o take.trc`` → the "trc" writer)."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import WRITERS, AbstractOutputWriter


def _load_writers() -> None:
    import openmocap_studio.io.c3d
    import openmocap_studio.io.csv_writer
    import openmocap_studio.io.trc  # noqa: F401


def writer_for_path(path: str | PathLike[str]) -> AbstractOutputWriter:
    """A new writer for ``path``'s extension; InputError naming the path otherwise.
    Also checks the folder exists, so no work is done for an output that cannot be written."""
    _load_writers()
    path = Path(path)
    suffix = path.suffix.lower()
    for name in WRITERS:
        cls = WRITERS.get(name)
        if getattr(cls, "extension", None) == suffix:
            if not path.parent.is_dir():
                raise InputError(f"folder {path.parent} does not exist", path)
            return cls()
    known = ", ".join(sorted(WRITERS.get(n).extension for n in WRITERS))
    raise InputError(f"unknown output type {suffix or '(none)'!r} (use {known})", path)
