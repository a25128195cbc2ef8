"""What a stage's ``Params`` dataclass says about its fields, for every front end.

The command line (commands/params_options.py), the settings file and the GUI's
parameters panel all read a stage's parameters from its frozen ``Params``
dataclass: the field names, their types, their defaults, and their help text,
which is the "Attributes:" section of the class docstring. This module reads
those, so that the three cannot drift. Light: standard library only (the
command line is built from it before numpy is imported).

A field that may be chosen automatically is typed ``X | Literal["auto"]`` and
holds the string :data:`AUTO` until a value is given.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from typing import Any, Literal

AUTO = "auto"
Auto = Literal["auto"]
_UnionType = type(int | str)


def field_docs(params: Any) -> dict[str, str]:
    """``{field: text}`` from the "Attributes:" sections of a params class (or
    instance) and its bases (Google style: ``name: text`` with deeper-indented
    continuation lines; ``a, b: text`` documents both)."""
    cls = params if isinstance(params, type) else type(params)
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        section: int | None = None  # indent of the "Attributes:" line while inside it
        entry: int | None = None  # indent of the entries
        current: list[str] = []
        for line in (klass.__doc__ or "").splitlines():
            stripped = line.strip()
            depth = len(line) - len(line.lstrip())
            if stripped == "Attributes:":
                section, entry, current = depth, None, []
                continue
            if section is None or not stripped:
                continue
            if depth <= section:
                section = None  # the next section began
                continue
            head = re.match(r"^([\w, ]+):\s*(.*)$", stripped)
            if head and (entry is None or depth <= entry):
                entry = depth
                current = [n.strip() for n in head.group(1).split(",") if n.strip()]
                for name in current:
                    docs[name] = head.group(2).strip()
            elif current:
                for name in current:
                    docs[name] = f"{docs[name]} {stripped}".strip()
    return docs


def field_types(params: Any) -> dict[str, Any]:
    """``{field: type}`` of a params class or instance (resolved annotations)."""
    cls = params if isinstance(params, type) else type(params)
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):
        return {f.name: f.type for f in dataclasses.fields(cls)}


def allows_auto(kind: Any) -> bool:
    """True when a field of type ``kind`` accepts :data:`AUTO`."""
    if typing.get_origin(kind) is Literal:
        return AUTO in typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, _UnionType):
        return any(allows_auto(a) for a in typing.get_args(kind))
    return False


def value_kind(kind: Any) -> type | None:
    """The scalar type of a field (``int``, ``float``, ``str``, ``bool``), ignoring
    an ``AUTO`` alternative; None for anything else (tuples, nested objects)."""
    if typing.get_origin(kind) is Literal:
        types = {type(v) for v in typing.get_args(kind) if v != AUTO}
        return types.pop() if len(types) == 1 else str
    if typing.get_origin(kind) in (typing.Union, _UnionType):
        scalars = {
            value_kind(a)
            for a in typing.get_args(kind)
            if a is not type(None) and not (typing.get_origin(a) is Literal and allows_auto(a))
        }
        scalars.discard(None)
        if float in scalars:
            return float  # int | float: a number
        return scalars.pop() if len(scalars) == 1 else None
    return kind if kind in (int, float, str, bool) else None


def choices(kind: Any) -> tuple[Any, ...]:
    """The allowed values of a ``Literal[...]`` field, else ``()``."""
    if typing.get_origin(kind) is Literal:
        return typing.get_args(kind)
    return ()


def parse_value(kind: Any, text: str) -> Any:
    """The value of a field of type ``kind`` written as ``text`` (a command-line
    word); ValueError with a readable message when it is not one."""
    text = text.strip()
    if allows_auto(kind) and text.lower() == AUTO:
        return AUTO
    allowed = choices(kind)
    if allowed:
        for value in allowed:
            if str(value) == text:
                return value
        raise ValueError(f"{text!r} is not one of {', '.join(str(v) for v in allowed)}")
    scalar = value_kind(kind)
    auto = " or 'auto'" if allows_auto(kind) else ""
    if scalar is bool:
        lowered = text.lower()
        if lowered in ("1", "true", "yes", "on"):
            return True
        if lowered in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"{text!r} is not true/false")
    if scalar is int:
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{text!r} is not an integer{auto}") from None
    if scalar is float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{text!r} is not a number{auto}") from None
    return text

