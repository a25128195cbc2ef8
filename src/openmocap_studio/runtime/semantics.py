"""Marker semantics: the names a user can give POIs, and the skeleton's bones.

The default names are the joints of resources/default_skeleton.bvh, shipped as
resources/default_names.txt (found with importlib.resources, so an installed
studio finds it too).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh_hierarchy import read_bvh_hierarchy
from openmocap_studio.io.text_file import read_text_file

RESOURCES = "openmocap_studio.resources"
DEFAULT_NAMES_FILE = "default_names.txt"
DEFAULT_SKELETON_FILE = "default_skeleton.bvh"


@dataclass(frozen=True)
class Semantics:
    """The names offered by the label chooser and the bones between them."""

    names: tuple[str, ...]
    bones: tuple[tuple[str, str], ...] = ()


def parse_names(text: str, source: str | PathLike[str] = "names") -> tuple[str, ...]:
    """One name a line; blank lines and ``#`` comments ignored, surrounding spaces
    stripped, repeats kept once. InputError when no name is left or a name has a tab."""
    names: dict[str, None] = {}
    for line_no, line in enumerate(text.splitlines(), 1):
        name = line.split("#", 1)[0].strip()
        if not name:
            continue
        if "\t" in name:
            raise InputError(f"line {line_no}: name {name!r} contains a tab", source)
        names.setdefault(name, None)
    if not names:
        raise InputError("has no names (one name a line expected)", source)
    return tuple(names)


def read_names(path: str | PathLike[str]) -> tuple[str, ...]:
    """The names of a text file (see :func:`parse_names`); InputError for an
    unreadable, binary or empty file."""
    path = Path(path)
    text = read_text_file(path, "text file of names", latin1_fallback=False)
    if any(ord(c) < 32 and c not in "\t\r\n\f\v" for c in text):
        raise InputError("has control characters (a binary file?)", path)
    return parse_names(text, path)


def resource_path(name: str) -> Path:
    """A file shipped in the top-level resources/ folder.

    An installed studio has it as the ``openmocap_studio.resources`` package; an
    editable install (setuptools' finder maps only top-level packages, not the
    nested package-dir) falls back to the checkout's resources/ folder."""
    try:
        return Path(str(resources.files(RESOURCES).joinpath(name)))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[3] / "resources" / name


def default_names() -> tuple[str, ...]:
    """The shipped default names (the joints of the default skeleton)."""
    return read_names(resource_path(DEFAULT_NAMES_FILE))


def default_skeleton_path() -> Path:
    """Path of the shipped default skeleton BVH."""
    return resource_path(DEFAULT_SKELETON_FILE)


def read_skeleton(path: str | PathLike[str]) -> Semantics:
    """Names (joints) and bones of a BVH file's HIERARCHY."""
    h = read_bvh_hierarchy(path)
    return Semantics(h.names, h.bones)
