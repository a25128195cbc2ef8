"""C3D files (file-formats.md §4), read and written with ezc3d.

Written layout: POINT:LABELS the marker names, POINT:RATE the frame rate,
POINT:UNITS the calibration units (``mm``), POINT:SCALE ``-1`` (IEEE float32
coordinates), one C3D frame per frame index from the first written (header
first frame 1; skipped indices are frames with every point missing). A missing
point has residual ``-1`` (and zero coordinates, as the standard asks); a present
point has residual and camera mask 0. (ezc3d 1.7 writes the mask into the byte
the C3D standard and the ``c3d`` package read as the residual, and a C3D
residual is quantised to POINT:SCALE units, so our px residuals are not stored.)
Metadata: ``MANUFACTURER:COMPANY/SOFTWARE/VERSION_LABEL``, ``POINT:DESCRIPTIONS``.

C3D stores float32: a coordinate keeps 24 significant bits, so round trips are
exact to 1e-4 mm for ``|x| < 1677 mm`` and to half a float32 step (6e-8
relative) beyond.

:class:`C3dWriter` keeps every frame in memory (ezc3d writes whole files) and
rewrites the file, atomically, every ``checkpoint_s`` seconds of wall time and
on close: a killed process leaves a valid C3D of all but the last few seconds.

:func:`read_c3d` reads the points of any C3D (analog data is ignored) and warns
(:class:`C3dWarning`) about what is odd in real files: a header frame count
that disagrees with the data, many missing samples, labels with spaces, empty
or repeated labels, subject prefixes, unknown units.
"""

from __future__ import annotations

import math
import os
import struct
import time
import warnings
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio import __version__
from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import WRITERS, AbstractOutputWriter, skipped_indices
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories

_MASK_CAMERAS = 7  # a C3D camera mask has 7 bits
_MANY_MISSING = 0.25  # warn when more than this fraction of samples is missing


class C3dWarning(UserWarning):
    """Something odd in a C3D file that was read anyway."""


def _ezc3d():  # type: ignore[no-untyped-def]
    import ezc3d  # imported late: a compiled extension the rest of io does not need

    return ezc3d


# --------------------------------------------------------------------- reading
def _param(group: dict, key: str, default: object = None) -> object:
    entry = group.get(key)
    if entry is None:
        return default
    return entry.get("value", default)


def _raw_header_frames(path: Path) -> tuple[int, int] | None:
    """(first, last) frame numbers (1-based) as written in the 512-byte header.

    ezc3d silently corrects a wrong last frame, so it is read here to warn."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
            fh.seek((head[0] - 1) * 512 if head[0] > 0 else 512)
            param_head = fh.read(4)
    except OSError:
        return None
    if len(head) < 512 or len(param_head) < 4:
        return None
    # Processor type 86 is MIPS (big endian); Intel (84) and DEC (85) store
    # 16-bit integers little endian.
    endian = ">" if param_head[3] == 86 else "<"
    first, last = struct.unpack(endian + "HH", head[6:10])
    return int(first), int(last)


def _clean_labels(labels: Sequence[str], path: Path, notes: list[str]) -> list[str]:
    names = [str(label).strip() for label in labels]
    spaced = [n for n in names if " " in n]
    if spaced:
        notes.append(f"{len(spaced)} labels hold spaces (e.g. {spaced[0]!r})")
    empty = [i for i, n in enumerate(names) if not n]
    for i in empty:
        names[i] = f"M{i + 1:03d}"
    if empty:
        notes.append(f"{len(empty)} empty labels named M001-style by position")
    seen: dict[str, int] = {}
    repeated: list[str] = []
    for i, n in enumerate(names):
        if n in seen:
            seen[n] += 1
            repeated.append(n)
            names[i] = f"{n}_{seen[n]}"
        else:
            seen[n] = 1
    if repeated:
        notes.append(f"repeated labels renamed with _2, _3... ({sorted(set(repeated))})")
    return names


def read_c3d(path: str | PathLike[str], *, zeros_as_missing: bool = False) -> MarkerTrajectories:
    """Read the 3D points of a C3D file into ``MarkerTrajectories`` ``(F, M, 3)``
    float64 in the file's POINT:UNITS (no axis conversion); NaN where the residual
    is negative (missing), and where a point is exactly (0, 0, 0) if
    ``zeros_as_missing``.

    ``first_frame`` is the header's first frame (1-based); ``time_s`` counts
    from it at POINT:RATE. Warns :class:`C3dWarning` once, listing everything odd.
    InputError naming the file for a file that is not a readable C3D, has no rate
    or no points.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found" if not path.exists() else "not a file", path)
    try:
        c3d = _ezc3d().c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError with C++ messages
        raise InputError(f"not a readable C3D file ({exc})", path) from None
    point = c3d["parameters"].get("POINT", {})
    notes: list[str] = []
    data = np.asarray(c3d["data"]["points"], np.float64)  # (4, M, F)
    if data.ndim != 3 or data.shape[1] == 0:
        raise InputError("no 3D points in the file", path)
    n_markers, n_frames = data.shape[1], data.shape[2]
    rate_value = _param(point, "RATE") or [c3d["header"]["points"]["frame_rate"]]
    rate = float(np.asarray(rate_value, np.float64).ravel()[0])
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"POINT:RATE is {rate}, expected a positive frame rate", path)

    labels = list(_param(point, "LABELS", []) or [])
    # Files with more than 255 points continue the list in LABELS2, LABELS3...
    for k in range(2, 100):
        more = _param(point, f"LABELS{k}")
        if more is None:
            break
        labels.extend(more)
    if len(labels) < n_markers:
        notes.append(f"{n_markers - len(labels)} points have no label")
        labels += [""] * (n_markers - len(labels))
    names = _clean_labels(labels[:n_markers], path, notes)

    subjects = c3d["parameters"].get("SUBJECTS", {})
    prefixes = [str(p) for p in (_param(subjects, "LABEL_PREFIXES", []) or []) if str(p)]
    if prefixes and int(np.asarray(_param(subjects, "USES_PREFIXES", [0])).ravel()[0]):
        notes.append(f"{len(prefixes)} subjects with label prefixes {prefixes}")

    units_value = _param(point, "UNITS", []) or []
    units = str(units_value[0]).strip() if len(units_value) else ""
    if units not in ("mm", "m"):
        notes.append(f"POINT:UNITS is {units or '(none)'!r}, read as mm")
        units = "mm"

    header = c3d["header"]["points"]
    first = int(header["first_frame"]) + 1  # ezc3d counts from 0
    raw = _raw_header_frames(path)
    if raw is not None and raw[1] - raw[0] + 1 != n_frames:
        notes.append(
            f"header says frames {raw[0]}-{raw[1]} but the file holds {n_frames} frames "
            f"(read {n_frames})"
        )
    declared = _param(point, "FRAMES")
    if declared is not None and len(declared):
        frames_param = int(np.asarray(declared).ravel()[0])
        # POINT:FRAMES is a signed 16-bit integer: long takes wrap (LONG_FRAMES holds them).
        if (
            frames_param not in (n_frames, n_frames - 65536)
            and _param(point, "LONG_FRAMES") is None
        ):
            notes.append(f"POINT:FRAMES is {frames_param} but the file holds {n_frames} frames")

    xyz = np.ascontiguousarray(data[:3].transpose(2, 1, 0))  # (F, M, 3)
    residuals = c3d["data"].get("meta_points", {}).get("residuals")
    if residuals is not None and np.size(residuals):
        missing = np.asarray(residuals, np.float64)[0].T < 0  # (F, M)
        xyz[missing] = np.nan
    xyz[~np.all(np.isfinite(xyz), axis=2)] = np.nan
    if zeros_as_missing:
        xyz[np.all(xyz == 0.0, axis=2)] = np.nan
    if xyz.size:
        fraction = float(np.isnan(xyz[..., 0]).mean())
        if fraction > _MANY_MISSING:
            notes.append(f"{fraction:.0%} of the point samples are missing")
    if notes:
        warnings.warn(f"{path}: " + "; ".join(notes), C3dWarning, stacklevel=2)
    return MarkerTrajectories(names=names, xyz=xyz, rate_hz=rate, units=units, first_frame=first)


# --------------------------------------------------------------------- writing
def _write_file(
    path: Path,
    names: Sequence[str],
    rate_hz: float,
    units: str,
    xyz: np.ndarray,
) -> None:
    """Write a whole C3D atomically (temporary file, then rename).

    ``xyz`` ``(F, M, 3)`` NaN where missing."""
    ezc3d = _ezc3d()
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [float(rate_hz)]
    point["LABELS"]["value"] = tuple(names)
    point["DESCRIPTIONS"]["value"] = tuple("" for _ in names)
    missing = ~np.all(np.isfinite(xyz), axis=2)  # (F, M)
    points = np.ones((4, len(names), len(xyz)), np.float64)
    points[:3] = np.where(missing[..., None], 0.0, xyz).transpose(2, 1, 0)
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {
        "residuals": np.where(missing, -1.0, 0.0).T[None],
        "camera_masks": np.zeros((_MASK_CAMERAS, len(names), len(xyz)), bool),
    }
    c3d.add_parameter("POINT", "UNITS", units)
    c3d.add_parameter("MANUFACTURER", "COMPANY", "OpenMoCap Studio")
    c3d.add_parameter("MANUFACTURER", "SOFTWARE", "openmocap-studio")
    c3d.add_parameter("MANUFACTURER", "VERSION_LABEL", __version__)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.c3d")  # ezc3d wants .c3d
    try:
        c3d.write(str(tmp))
        os.replace(tmp, path)
    except Exception as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"cannot write C3D ({exc})", path) from None


@WRITERS.register("c3d")
class C3dWriter(AbstractOutputWriter):
    """C3D writer (layout in the module docstring). Frames are kept in memory and
    the file is rewritten every ``checkpoint_s`` seconds (at least four times the
    last write's duration, so a long take does not spend its time writing; 0: after
    every frame) and on :meth:`close`."""

    extension = ".c3d"

    def __init__(self, checkpoint_s: float = 2.0) -> None:
        self.checkpoint_s = float(checkpoint_s)
        self.path: Path | None = None
        self.names: tuple[str, ...] = ()
        self.rate_hz = 0.0
        self.units = "mm"
        self._xyz: list[np.ndarray] = []
        self._first_index: int | None = None
        self._last_index: int | None = None
        self._open = False
        self._closed = False
        self._dirty = False
        self._next_write = 0.0
        self._mapping: dict[tuple[str, ...], np.ndarray] = {}

    @property
    def frames_written(self) -> int:
        return len(self._xyz)

    def open(
        self, path: str | PathLike[str], names: Sequence[str], rate_hz: float, units: str = "mm"
    ) -> None:
        """Start ``path``: checks it can be written (the file itself appears with the
        first frame: a C3D cannot hold zero frames). InputError for a missing or
        unwritable folder, repeated or unwritable names, a bad rate."""
        if self._open or self._closed:
            raise ValueError("C3dWriter is already open (one file per writer)")
        path = Path(path)
        self.path = path
        if not path.parent.is_dir():
            raise InputError(f"folder {str(path.parent)!r} does not exist", path)
        if path.is_dir():
            raise InputError("is a folder, expected a file name", path)
        names = tuple(str(n) for n in names)
        for name in names:
            if not name.strip() or not name.isascii():
                raise InputError(f"marker name {name!r} is empty or not ASCII", path)
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise InputError(f"marker names repeat: {dupes}", path)
        if not names:
            raise InputError("no marker names: a C3D needs at least one point", path)
        if isinstance(rate_hz, bool) or not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"frame rate must be positive, got {rate_hz!r}", path)
        if units not in ("mm", "m", "unitless"):
            raise InputError(f"bad units {units!r} (mm, m or unitless)", path)
        probe = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            probe.touch()
            probe.unlink()
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror or exc})", path) from None
        self.names, self.rate_hz, self.units = names, float(rate_hz), units
        self._open = True

    def write_frame(self, reconstruction: Reconstruction) -> None:
        """Add frame ``reconstruction.index`` (after empty frames for skipped
        indices). ValueError when not open or the index does not increase."""
        if not self._open:
            raise ValueError("C3dWriter is not open")
        index = int(reconstruction.index)
        m = len(self.names)
        for _ in skipped_indices(self.path, self._last_index, index):
            self._xyz.append(np.full((m, 3), np.nan))
        if self._first_index is None:
            self._first_index = index
        positions = self._mapping.get(reconstruction.names)
        if positions is None:
            lookup = {n: i for i, n in enumerate(reconstruction.names)}
            positions = np.array([lookup.get(n, -1) for n in self.names], np.int64)
            self._mapping[reconstruction.names] = positions
        have = positions >= 0
        xyz = np.full((m, 3), np.nan)
        xyz[have] = reconstruction.xyz[positions[have]]
        self._xyz.append(xyz)
        self._dirty = True
        self._last_index = index
        if time.monotonic() >= self._next_write:
            self._flush()

    def close(self) -> None:
        """Write the file with every frame (idempotent; no file when no frame came)."""
        if self._open and self._dirty and self._xyz:
            self._flush()
        self._open = False
        self._closed = True

    def _flush(self) -> None:
        assert self.path is not None
        m = len(self.names)
        start = time.monotonic()
        _write_file(
            self.path,
            self.names,
            self.rate_hz,
            self.units,
            np.array(self._xyz, np.float64).reshape(-1, m, 3),
        )
        took = time.monotonic() - start
        self._dirty = False
        # checkpoint_s 0 rewrites after every frame (slow; for tests and short takes).
        wait = max(self.checkpoint_s, 4.0 * took) if self.checkpoint_s > 0 else 0.0
        self._next_write = time.monotonic() + wait


def write_c3d(trajectories: MarkerTrajectories, path: str | PathLike[str]) -> None:
    """Write whole trajectories as a C3D (same checks and layout as :class:`C3dWriter`;
    frames renumbered from 1)."""
    names = tuple(trajectories.names)
    zeros = np.zeros(len(names))
    with C3dWriter(checkpoint_s=math.inf) as writer:
        writer.open(path, names, trajectories.rate_hz, trajectories.units)
        for i, xyz in enumerate(trajectories.xyz):
            writer.write_frame(Reconstruction(i, i / trajectories.rate_hz, names, xyz, zeros))
