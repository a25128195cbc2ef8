"""Reading and writing the studio's versioned JSON documents (take, calibration, labels).

Every reader here raises :class:`~openmocap_studio.errors.InputError` naming the
file and the problem; the small ``check_*`` helpers do the same for one value,
so the format readers stay short and their messages uniform.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from datetime import UTC, datetime
from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.errors import InputError

Source = str | PathLike[str]

# An innermost JSON array of numbers as ``json.dumps(indent=2)`` writes it, one
# number per line. Raw newlines cannot occur inside JSON strings, so requiring
# them keeps the pattern away from brackets inside string values.
_NUMBER = r"-?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?"
_NUMERIC_ARRAY = re.compile(rf"\[\n\s*({_NUMBER}(?:,\n\s*{_NUMBER})*)\n\s*\]")


def now_iso8601() -> str:
    """The current time as ISO 8601 with the UTC offset, to the second."""
    return datetime.now(UTC).astimezone().isoformat(timespec="seconds")


def read_json_document(path: Source, fmt: str, version: int = 1) -> dict[str, Any]:
    """Load a JSON object whose ``"format"`` is ``fmt`` and ``"version"`` is ``version``.

    Raises InputError naming ``path`` for a missing or unreadable file, garbled
    JSON, a top level that is not an object, or a wrong format or version.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except IsADirectoryError:
        raise InputError("is a folder, expected a JSON file", path) from None
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text", path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})", path
        ) from None
    if not isinstance(doc, dict):
        raise InputError("must hold a JSON object { ... }", path)
    if "format" not in doc:
        raise InputError(f'missing key "format" (expected {fmt!r})', path)
    if doc["format"] != fmt:
        raise InputError(f'"format" is {doc["format"]!r}, expected {fmt!r}', path)
    if "version" not in doc:
        raise InputError('missing key "version"', path)
    got = doc["version"]
    if not _is_int(got):
        raise InputError(f'"version" must be an integer, got {got!r}', path)
    if got != version:
        raise InputError(f"unsupported version {got}; this studio reads version {version}", path)
    return doc


def dumps_document(doc: dict[str, Any]) -> str:
    """``doc`` as JSON with indent 2, arrays of numbers kept on one line
    (``"t": [0.0, 10.5, 2000.0]``) so matrices stay readable. Refuses NaN/inf."""
    text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False)
    text = _NUMERIC_ARRAY.sub(lambda m: "[" + ", ".join(re.split(r",\n\s*", m[1])) + "]", text)
    return text + "\n"


def write_text_atomic(path: Source, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` via a temporary file in the same folder and
    ``os.replace``: a reader (or a crash) sees the old file or the new one, never half."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_document(path: Source, doc: dict[str, Any]) -> None:
    """Write ``doc`` (see :func:`dumps_document`) atomically to ``path``."""
    write_text_atomic(path, dumps_document(doc))


# ---------------------------------------------------------------- value checks
def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def require_key(obj: dict[str, Any], key: str, where: str, source: Source) -> Any:
    """``obj[key]``; InputError ``"<where>: missing key "<key>""`` otherwise."""
    if key not in obj:
        prefix = f"{where}: " if where else ""
        raise InputError(f'{prefix}missing key "{key}"', source)
    return obj[key]


def check_int(value: object, what: str, source: Source, minimum: int | None = None) -> int:
    """``value`` as an int (JSON integer, not bool), at least ``minimum``."""
    if not _is_int(value):
        raise InputError(f"{what} must be an integer, got {value!r}", source)
    if minimum is not None and value < minimum:  # type: ignore[operator]
        raise InputError(f"{what} must be >= {minimum}, got {value}", source)
    return int(value)  # type: ignore[arg-type]


def check_number(value: object, what: str, source: Source, *, positive: bool = False) -> float:
    """``value`` as a finite float (and > 0 when ``positive``)."""
    if not _is_number(value) or not math.isfinite(value):  # type: ignore[arg-type]
        raise InputError(f"{what} must be a finite number, got {value!r}", source)
    if positive and value <= 0:  # type: ignore[operator]
        raise InputError(f"{what} must be positive, got {value}", source)
    return float(value)  # type: ignore[arg-type]


def check_str(value: object, what: str, source: Source) -> str:
    """``value`` as a non-empty string."""
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{what} must be a non-empty string, got {value!r}", source)
    return value


def optional_str(obj: dict[str, Any], key: str, source: Source) -> str | None:
    """``obj[key]`` when present and not null (it must then be a string)."""
    value = obj.get(key)
    if value is None:
        return None
    if not isinstance(value, str):
        raise InputError(f'"{key}" must be a string, got {value!r}', source)
    return value
