"""Reading a small text file with errors a user can act on."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError


def read_text_file(path: str | PathLike[str], kind: str, *, latin1_fallback: bool = True) -> str:
    """The text of ``path`` (UTF-8, a BOM allowed; Latin-1 when it is not UTF-8 and
    ``latin1_fallback``). InputError naming the file when it cannot be read, is
    binary (a NUL byte) or is not text; ``kind`` names what it should be
    ("BVH text file", "text file of names")."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path) from None
    if b"\0" in raw:
        raise InputError(f"is a binary file, not a {kind}", path)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        if latin1_fallback:
            return raw.decode("latin-1")
        raise InputError("is not UTF-8 text", path) from None
