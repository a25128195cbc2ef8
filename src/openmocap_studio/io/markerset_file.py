"""Marker-set files (file-formats.md §7): a subject's or an object's markers, their
reference pose and segments, for labelling with no clicks.

Beyond the contract, a learned set (``openmocap-studio markerset``) carries its
distance statistics in a key of our own::

    "distances": [{"a": "LASI", "b": "RASI", "mean": 240.1, "std": 0.8,
                   "min": 238.2, "max": 242.0}, ...]

(in ``units``). Other unknown top-level keys are kept in ``MarkerSet.extra`` and
written back; unknown keys inside a marker or segment entry are ignored.
"""

from __future__ import annotations

import math
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.json_file import (
    check_number,
    check_str,
    read_json_document,
    require_key,
    write_json_document,
)
from openmocap_studio.model.body_checks import check_rigid_bodies
from openmocap_studio.model.marker_set import DistanceStats, MarkerSet, Segment

MARKERSET_FORMAT = "openmocap-markerset"
MARKERSET_VERSION = 1
#: The top-level keys this module reads and writes; any other is kept in ``extra``.
KNOWN_KEYS = ("format", "version", "units", "markers", "segments", "distances")
# Decimals written for positions and distances: a micrometre in mm.
_DECIMALS = 6


def _check_list(value: object, what: str, source: Path) -> list[Any]:
    if not isinstance(value, list):
        raise InputError(f"{what} must be a list [...], got {value!r}", source)
    return value


def _check_object(value: object, what: str, fields: str, source: Path) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError(f"{what} must be an object {{{fields}}}, got {value!r}", source)
    return value


def _read_markers(raw: object, path: Path) -> tuple[list[str], np.ndarray]:
    """Names and ``(M, 3)`` float64 positions (NaN rows where none is given)."""
    entries = _check_list(raw, '"markers"', path)
    names: list[str] = []
    positions = np.full((len(entries), 3), np.nan)
    for number, entry in enumerate(entries):
        what = f"marker #{number}"
        entry = _check_object(entry, what, "name, position", path)
        name = check_str(require_key(entry, "name", what, path), f"{what} name", path)
        if name in names:
            raise InputError(f"marker name {name!r} is given twice", path)
        names.append(name)
        position = entry.get("position")
        if position is None:
            continue
        if not isinstance(position, list) or len(position) != 3:
            raise InputError(
                f'marker {name!r}: "position" must be 3 numbers [x, y, z], got {position!r}',
                path,
            )
        for axis, value in zip("xyz", position, strict=True):
            check_number(value, f"marker {name!r} position {axis}", path)
        positions[number] = position
    return names, positions


def _read_segments(raw: object, names: list[str], path: Path) -> list[Segment]:
    known = set(names)
    segments: list[Segment] = []
    for number, entry in enumerate(_check_list(raw, '"segments"', path)):
        what = f"segment #{number}"
        entry = _check_object(entry, what, "name, markers, rigid", path)
        name = check_str(require_key(entry, "name", what, path), f"{what} name", path)
        what = f"segment {name!r}"
        if any(s.name == name for s in segments):
            raise InputError(f"segment name {name!r} is given twice", path)
        members = _check_list(require_key(entry, "markers", what, path), f'{what} "markers"', path)
        for member in members:
            check_str(member, f"{what}: a marker name", path)
        if len(members) < 2:
            raise InputError(f"{what} must list at least 2 markers, got {members!r}", path)
        unknown = [m for m in members if m not in known]
        if unknown:
            raise InputError(f"{what} names unknown marker(s) {', '.join(unknown)}", path)
        twice = sorted({m for m in members if members.count(m) > 1})
        if twice:
            raise InputError(f"{what} lists marker(s) {', '.join(twice)} twice", path)
        rigid = entry.get("rigid", False)
        if not isinstance(rigid, bool):
            raise InputError(f'{what}: "rigid" must be true or false, got {rigid!r}', path)
        segments.append(Segment(name, tuple(members), rigid))
    return segments


def _read_distances(raw: object, names: list[str], path: Path) -> list[DistanceStats]:
    known = set(names)
    stats: list[DistanceStats] = []
    seen: set[frozenset[str]] = set()
    for number, entry in enumerate(_check_list(raw, '"distances"', path)):
        what = f"distance #{number}"
        entry = _check_object(entry, what, "a, b, mean, std, min, max", path)
        a = check_str(require_key(entry, "a", what, path), f"{what} a", path)
        b = check_str(require_key(entry, "b", what, path), f"{what} b", path)
        what = f"distance {a}-{b}"
        for m in (a, b):
            if m not in known:
                raise InputError(f"{what} names unknown marker {m!r}", path)
        if a == b:
            raise InputError(f"{what} pairs a marker with itself", path)
        if frozenset((a, b)) in seen:
            raise InputError(f"{what} is given twice", path)
        seen.add(frozenset((a, b)))
        values = {
            key: check_number(require_key(entry, key, what, path), f"{what} {key}", path)
            for key in ("mean", "std", "min", "max")
        }
        if values["std"] < 0 or values["min"] < 0:
            raise InputError(f"{what}: std and min must be >= 0, got {values}", path)
        # The file holds rounded values: allow the rounding in the ordering check.
        slack = 10.0 ** (1 - _DECIMALS)
        if not values["min"] - slack <= values["mean"] <= values["max"] + slack:
            raise InputError(f"{what}: needs min <= mean <= max, got {values}", path)
        stats.append(DistanceStats(a, b, **values))
    return stats


def read_marker_set(path: str | PathLike[str]) -> MarkerSet:
    """Read and validate a marker-set file.

    Raises InputError naming the file for a wrong format/version; ``units`` missing
    or not a string; ``markers`` not a list of ``{name, position}`` with unique
    names and ``position`` 3 finite numbers; a segment without a name, with fewer
    than 2 markers, naming an unknown marker or one twice, or ``rigid`` not a bool;
    a rigid body with fewer than 3 markers, a marker without ``position``, or
    collinear markers; two rigid bodies whose distance patterns are too alike
    (model/body_checks.py); a malformed ``distances`` entry.
    """
    path = Path(path)
    doc = read_json_document(path, MARKERSET_FORMAT, MARKERSET_VERSION)
    units = require_key(doc, "units", "", path)
    if not isinstance(units, str) or not units.strip():
        raise InputError(f'"units" must be a string such as "mm", got {units!r}', path)
    names, positions = _read_markers(require_key(doc, "markers", "", path), path)
    if not names:
        raise InputError('"markers" is empty: a marker set needs at least one marker', path)
    segments = _read_segments(doc.get("segments", []), names, path)
    distances = _read_distances(doc.get("distances", []), names, path)
    extra = {k: v for k, v in doc.items() if k not in KNOWN_KEYS}
    marker_set = MarkerSet(tuple(names), positions, tuple(segments), units, tuple(distances), extra)
    check_rigid_bodies(marker_set, source=path)
    return marker_set


def _number(value: float) -> float:
    return round(float(value), _DECIMALS)


def marker_set_document(marker_set: MarkerSet) -> dict[str, Any]:
    """The JSON object of ``marker_set`` (positions omitted where NaN)."""
    markers: list[dict[str, Any]] = []
    for name, position in zip(marker_set.names, marker_set.positions, strict=True):
        entry: dict[str, Any] = {"name": name}
        if np.isfinite(position).all():
            entry["position"] = [_number(v) for v in position]
        markers.append(entry)
    doc: dict[str, Any] = {
        "format": MARKERSET_FORMAT,
        "version": MARKERSET_VERSION,
        "units": marker_set.units,
        "markers": markers,
        "segments": [
            {"name": s.name, "markers": list(s.markers), "rigid": bool(s.rigid)}
            for s in marker_set.segments
        ],
    }
    if marker_set.distances:
        doc["distances"] = [
            {
                "a": s.a,
                "b": s.b,
                "mean": _number(s.mean),
                "std": _number(s.std),
                "min": _number(s.min),
                "max": _number(s.max),
            }
            for s in marker_set.distances
        ]
    for key, value in marker_set.extra.items():
        if key not in KNOWN_KEYS:
            doc[key] = value
    return doc


def write_marker_set(marker_set: MarkerSet, path: str | PathLike[str]) -> None:
    """Write ``marker_set`` (indent 2) atomically.

    Refuses (InputError naming ``path``) what :func:`read_marker_set` would refuse,
    so a written set always reads back: a missing folder, rigid bodies that cannot
    be solved or told apart, non-finite distance statistics, ``extra`` values that
    are not JSON."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"folder {str(path.parent)!r} does not exist", path)
    check_rigid_bodies(marker_set, source=path)
    for s in marker_set.distances:
        if not all(math.isfinite(v) for v in (s.mean, s.std, s.min, s.max)):
            raise InputError(f"distance {s.a}-{s.b}: statistics must be finite, got {s}", path)
    try:
        write_json_document(path, marker_set_document(marker_set))
    except (TypeError, ValueError) as exc:  # NaN/inf or non-JSON values in extra
        raise InputError(f"cannot write marker set ({exc})", path) from None
