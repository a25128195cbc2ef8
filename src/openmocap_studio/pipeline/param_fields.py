"""What a stage's ``Params`` dataclass says about its fields, for every front end.

The command line (commands/params_options.py), the settings file and the GUI's
parameters panel all read a stage's parameters from its frozen ``Params``
dataclass: the field names, their types, their defaults, and their help text,
which is the "Attributes:" section of the class docstring. This module reads
those, so that the three cannot drift. Light: standard library only (the
command line is built from it before numpy is imported).

A field that may be chosen automatically is typed ``X | Literal["auto"]`` and
holds the string :data:`AUTO` until a value is given.

A field's metadata says how the front ends show it (:func:`option` writes it):
``"cli"`` (it is a command-line option and a field of the forms built from the
class), ``"flag"`` (its command-line flag when not ``--field-name``),
``"metavar"``, ``"label"`` (its form label), ``"unit"`` (the form's suffix),
``"bounds"`` (``(lo, hi)`` of the form's spin box), ``"decimals"``, and
``"parse"`` / ``"text"`` (text -> value -> text, for a value that is not a
scalar, e.g. ``"7x7"`` for ``(7, 7)``).
"""

from __future__ import annotations

import dataclasses
import numbers
import re
import sys
import typing
from collections.abc import Callable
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
        pass
    # One annotation naming a heavy type imported only for type checking (e.g. a
    # Calibration) must not leave every other field's type a string (eval of the
    # annotation in its module is what get_type_hints does).
    module = vars(sys.modules[cls.__module__]) if cls.__module__ in sys.modules else {}
    types: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        try:
            types[f.name] = eval(f.type, module) if isinstance(f.type, str) else f.type
        except (NameError, TypeError, SyntaxError):
            types[f.name] = f.type
    return types


def option(
    default: Any,
    label: str,
    *,
    flag: str | None = None,
    metavar: str | None = None,
    unit: str | None = None,
    bounds: tuple[float, float] | None = None,
    decimals: int | None = None,
    parse: Callable[[str], Any] | None = None,
    text: Callable[[Any], str] | None = None,
) -> Any:
    """A dataclass field that front ends offer: a command-line flag and a form
    field, with the metadata described in the module docstring."""
    given = {
        "flag": flag,
        "metavar": metavar,
        "unit": unit,
        "bounds": bounds,
        "decimals": decimals,
        "parse": parse,
        "text": text,
    }
    metadata = {"cli": True, "label": label} | {k: v for k, v in given.items() if v is not None}
    return dataclasses.field(default=default, metadata=metadata)


def option_fields(params_cls: type) -> list[dataclasses.Field]:
    """The fields of ``params_cls`` the front ends offer (metadata ``"cli"``), in order."""
    return [f for f in dataclasses.fields(params_cls) if f.metadata.get("cli")]


def field_text(f: dataclasses.Field, value: Any) -> str:
    """``value`` of field ``f`` as a user writes it (``(7, 7)`` -> ``"7x7"``)."""
    text = f.metadata.get("text")
    return text(value) if text is not None else str(value)


def parse_field(f: dataclasses.Field, kind: Any, text: str) -> Any:
    """The value of field ``f`` (type ``kind``) written as ``text``: its metadata's
    ``"parse"`` when it has one, else :func:`parse_value`. ValueError (or the
    parser's InputError) when it is not one."""
    parse = f.metadata.get("parse")
    return parse(text.strip()) if parse is not None else parse_value(kind, text)


def is_int(value: Any) -> bool:
    """An integer (numpy's too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A real number (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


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
