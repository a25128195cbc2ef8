"""The HIERARCHY section of a BVH file: joint names and the bones between them.

Only what the studio's semantics need (the names a user gives to markers and the
(parent, child) pairs drawn as bones): ``ROOT``/``JOINT`` names in file order,
``End Site`` blocks skipped, and reading stops at ``MOTION`` (a file with or
without motion data reads the same; the original OpenMoCap crashed on MOTION).
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError
from openmocap_studio.io.text_file import read_text_file


@dataclass(frozen=True)
class BvhHierarchy:
    """Joints of a BVH skeleton.

    Attributes:
        names: joint names in file order (the root first), End Sites excluded.
        bones: ``(parent, child)`` name pairs, one per non-root joint, in file order.
    """

    names: tuple[str, ...]
    bones: tuple[tuple[str, str], ...]


def read_bvh_hierarchy(path: str | PathLike[str]) -> BvhHierarchy:
    """Parse ``path``'s HIERARCHY; InputError naming the file for a file that is not
    text, has no HIERARCHY/ROOT, unbalanced braces, a joint without a name, or a
    name used twice."""
    return parse_bvh_hierarchy(read_text_file(path, "BVH text file"), Path(path))


def parse_bvh_hierarchy(text: str, source: str | PathLike[str] = "BVH") -> BvhHierarchy:
    """Parse BVH text (see :func:`read_bvh_hierarchy`)."""
    tokens: list[tuple[int, str]] = []
    for line_no, line in enumerate(text.splitlines(), 1):
        tokens.extend(
            (line_no, tok) for tok in line.replace("{", " { ").replace("}", " } ").split()
        )
    if not tokens or tokens[0][1].upper() != "HIERARCHY":
        raise InputError("does not start with HIERARCHY (not a BVH file)", source)
    names: list[str] = []
    bones: list[tuple[str, str]] = []
    # Stack of open blocks: a joint name, or None for an End Site block.
    stack: list[str | None] = []
    pending: str | bool | None = False  # name (or None for End Site) awaiting its "{"
    i = 1
    seen_root = False
    while i < len(tokens):
        line_no, tok = tokens[i]
        key = tok.upper()
        if key == "MOTION" and not stack:
            break
        if key in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens) or tokens[i + 1][1] in ("{", "}"):
                raise InputError(f"line {line_no}: {tok} without a name", source)
            name = tokens[i + 1][1]
            if key == "ROOT":
                if stack:
                    raise InputError(f"line {line_no}: ROOT inside another joint", source)
                seen_root = True
            elif not stack or stack[-1] is None:
                raise InputError(f"line {line_no}: JOINT {name} outside a joint", source)
            if name in names:
                raise InputError(f"line {line_no}: joint name {name!r} is used twice", source)
            names.append(name)
            parent = next((s for s in reversed(stack) if s is not None), None)
            if parent is not None:
                bones.append((parent, name))
            pending = name
            i += 2
            continue
        if key == "END":
            pending = None
            i += 2 if i + 1 < len(tokens) and tokens[i + 1][1].upper() == "SITE" else 1
            continue
        if tok == "{":
            if pending is False:
                raise InputError(f"line {line_no}: '{{' without a joint", source)
            stack.append(pending)  # type: ignore[arg-type]
            pending = False
        elif tok == "}":
            if not stack:
                raise InputError(f"line {line_no}: unbalanced '}}'", source)
            stack.pop()
        i += 1
    if stack:
        raise InputError(f"the block of {stack[-1] or 'an End Site'} is not closed", source)
    if not seen_root:
        raise InputError("has no ROOT joint", source)
    return BvhHierarchy(tuple(names), tuple(bones))
