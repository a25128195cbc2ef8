"""Rigid-body poses as CSV (file-formats.md §8, ``process --poses POSES.csv``).

Layout (comma separated, ``\\n`` line ends, UTF-8)::

    frame,time_s,body,x_mm,y_mm,z_mm,qw,qx,qy,qz,markers,residual_mm
    0,0.000000,drone1,-412.310000,220.050000,1034.770000,0.923900000,0.000000000,0.000000000,0.382700000,4,0.210000
    1,0.010000,drone1,,,,,,,,2,

- One row per rigid body of the marker set per frame written, in the marker
  set's body order; ``frame`` is the take's frame index (0-based, as the frame
  files are named), ``time_s`` seconds from the take's start (6 decimals).
- ``x_mm..z_mm``: the body frame's origin in the world, mm (6 decimals);
  ``qw..qz``: the unit quaternion of the rotation body → world (9 decimals).
- ``markers``: how many of the body's markers the pose was fitted to (seen and
  kept: a seen marker rejected as not fitting is not counted); ``residual_mm``:
  their RMS distance to the fitted body, mm.
- A frame where a body was not found: its row with the seven pose cells empty,
  ``markers`` the number of its markers that were seen in the frame (0 or more:
  too few, collinear, or not fitting the body) and ``residual_mm`` empty.
- The file is always mm. Poses from
  :class:`~openmocap_studio.pipeline.labelling.rigid_body.RigidBodySolver` are mm
  whatever the calibration's units (it converts); poses in other units are
  converted with ``scale_to_mm`` (1000 for metres).
- Every frame's rows are flushed to the OS at once, so a killed process leaves
  every frame written; a body name holding a comma or a quote is quoted
  (RFC 4180).

This module does not import the pipeline: it writes anything with a pose's
fields (:class:`PoseLike`), such as the solver's ``BodyPose``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from types import TracebackType
from typing import Protocol, TextIO

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.text_file import read_text_file
from openmocap_studio.model.marker_set import MarkerSet
from openmocap_studio.model.reconstruction import Reconstruction

HEADER = (
    "frame",
    "time_s",
    "body",
    "x_mm",
    "y_mm",
    "z_mm",
    "qw",
    "qx",
    "qy",
    "qz",
    "markers",
    "residual_mm",
)


class PoseLike(Protocol):
    """What the writer reads of a pose (the solver's ``BodyPose`` has it)."""

    @property
    def body(self) -> str: ...
    @property
    def position_mm(self) -> np.ndarray: ...
    @property
    def quaternion(self) -> np.ndarray: ...
    @property
    def markers(self) -> int: ...
    @property
    def residual_mm(self) -> float: ...


def _number(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    # "-0.000000" is a zero: write it as one.
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


class PosesWriter:
    """Incremental writer of the poses CSV (layout in the module docstring).

    Usage::

        with PosesWriter() as poses_out:
            poses_out.open("take_poses.csv", marker_set)
            for rec in reconstructions:
                poses_out.write_frame(rec, solver.solve(rec))

    Attributes:
        path: the file; bodies: the rigid bodies' names, in row order.
        frames_written, rows_written: counts so far.
    """

    def __init__(self) -> None:
        self.path: Path | None = None
        self.bodies: tuple[str, ...] = ()
        self.scale_to_mm = 1.0
        self.frames_written = 0
        self.rows_written = 0
        self._markers: tuple[tuple[str, ...], ...] = ()
        self._slots: dict[tuple[str, ...], list[list[int]]] = {}
        self._file: TextIO | None = None
        self._closed = False
        self._last_index: int | None = None

    def open(
        self, path: str | PathLike[str], marker_set: MarkerSet, *, scale_to_mm: float = 1.0
    ) -> None:
        """Create (truncate) ``path`` and write the header; the rows will be the
        ``marker_set``'s rigid bodies. ``scale_to_mm`` multiplies positions and
        residuals (1: the poses are mm already). InputError naming the file when
        its folder does not exist or it cannot be written, a body name is empty
        or holds a line break, or the marker set has no rigid body."""
        if self._file is not None or self._closed:
            raise ValueError("PosesWriter is already open (one file per writer)")
        path = Path(path)
        self.path = path
        if not path.parent.is_dir():
            raise InputError(f"folder {str(path.parent)!r} does not exist", path)
        if path.is_dir():
            raise InputError("is a folder, expected a file name", path)
        bodies = marker_set.rigid_bodies
        if not bodies:
            raise InputError("the marker set has no rigid body (segment with rigid: true)", path)
        for body in bodies:
            if not body.name.strip() or any(ch in body.name for ch in "\r\n"):
                raise InputError(f"rigid body name {body.name!r} is empty or has a newline", path)
        if isinstance(scale_to_mm, bool) or not (math.isfinite(scale_to_mm) and scale_to_mm > 0):
            raise InputError(f"scale_to_mm must be positive, got {scale_to_mm!r}", path)
        self.bodies = tuple(b.name for b in bodies)
        self._markers = tuple(b.markers for b in bodies)
        self.scale_to_mm = float(scale_to_mm)
        try:
            # Kept open across frames; write_frame flushes each frame to the OS.
            self._file = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror or exc})", path) from None
        self._file.write(",".join(HEADER) + "\n")
        self._file.flush()

    def seen_markers(self, rec: Reconstruction) -> list[int]:
        """Per body: how many of its markers ``rec`` has a position for."""
        slots = self._slots.get(rec.names)
        if slots is None:
            where = {n: i for i, n in enumerate(rec.names)}
            slots = [[where[m] for m in markers if m in where] for markers in self._markers]
            self._slots[rec.names] = slots
        valid = rec.valid
        return [int(valid[s].sum()) for s in slots]

    def write_frame(self, rec: Reconstruction, poses: Sequence[PoseLike | None]) -> None:
        """Append the rows of frame ``rec.index``: ``poses`` one per body in
        :attr:`bodies` order (None: not found). ValueError when not open, the
        frame index does not increase, or ``poses`` does not match the bodies."""
        if self._file is None:
            raise ValueError("PosesWriter is not open")
        index = int(rec.index)
        if self._last_index is not None and index <= self._last_index:
            raise ValueError(
                f"{self.path}: frame {index} after frame {self._last_index} "
                "(frame indices must increase)"
            )
        if len(poses) != len(self.bodies):
            raise ValueError(f"{len(poses)} poses for {len(self.bodies)} rigid bodies")
        seen = self.seen_markers(rec)
        time_cell = _number(float(rec.time_s), 6)
        buffer = io.StringIO()
        rows = csv.writer(buffer, lineterminator="\n")
        for name, pose, count in zip(self.bodies, poses, seen, strict=True):
            cells = [str(index), time_cell, name]
            if pose is not None and pose.body != name:
                raise ValueError(f"pose of {pose.body!r} given for rigid body {name!r}")
            position = np.full(3, np.nan) if pose is None else np.asarray(pose.position_mm, float)
            quaternion = np.full(4, np.nan) if pose is None else np.asarray(pose.quaternion, float)
            if pose is None or not (np.isfinite(position).all() and np.isfinite(quaternion).all()):
                # Not found (a pose with NaN is not one either): empty, never zeros.
                cells += [""] * 7 + [str(count), ""]
            else:
                residual = float(pose.residual_mm) * self.scale_to_mm
                cells += [_number(v * self.scale_to_mm, 6) for v in position.tolist()]
                cells += [_number(v, 9) for v in quaternion.tolist()]
                cells.append(str(int(pose.markers)))
                cells.append(_number(residual, 6) if math.isfinite(residual) else "")
            rows.writerow(cells)
        self._file.write(buffer.getvalue())
        self._file.flush()
        self._last_index = index
        self.frames_written += 1
        self.rows_written += len(self.bodies)

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._closed = True

    def __enter__(self) -> PosesWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@dataclass(frozen=True, eq=False)
class PosesTable:
    """A poses CSV read back: F frames × B bodies.

    Attributes:
        frames: ``(F,)`` int64 the frame indices, increasing.
        time_s: ``(F,)`` float64 s.
        bodies: the B body names, in the file's order.
        position_mm: ``(F, B, 3)`` float64 mm, NaN where the body was not found.
        quaternion: ``(F, B, 4)`` float64 ``(w, x, y, z)``, NaN where not found.
        markers: ``(F, B)`` int64, the ``markers`` cell (-1: no row for the body).
        residual_mm: ``(F, B)`` float64 mm, NaN where empty.
    """

    frames: np.ndarray
    time_s: np.ndarray
    bodies: tuple[str, ...]
    position_mm: np.ndarray
    quaternion: np.ndarray
    markers: np.ndarray
    residual_mm: np.ndarray

    @property
    def found(self) -> np.ndarray:
        """``(F, B)`` bool: the body has a pose in the frame."""
        return np.isfinite(self.position_mm).all(axis=2)

    def body_index(self, name: str) -> int:
        return self.bodies.index(name)


def read_poses(path: str | PathLike[str]) -> PosesTable:
    """Read a poses CSV (§8). InputError naming the file (and line) when it cannot
    be read, the header is not the §8 header, a row has the wrong number of cells,
    a cell is not a number, a pose is partly empty, a body repeats in a frame, or
    the frames go back."""
    path = Path(path)
    text = read_text_file(path, "poses CSV file", latin1_fallback=False)
    records = list(csv.reader(io.StringIO(text, newline="")))
    if not records or tuple(c.strip() for c in records[0]) != HEADER:
        raise InputError(f"line 1: expected the header {','.join(HEADER)!r}", path)
    frames: list[int] = []
    times: list[float] = []
    bodies: dict[str, int] = {}
    cells: dict[tuple[int, int], tuple[list[float], int, float]] = {}
    for line_no, record in enumerate(records[1:], start=2):
        if not record or not "".join(record).strip():
            continue
        if len(record) != len(HEADER):
            raise InputError(f"line {line_no}: {len(record)} cells, expected {len(HEADER)}", path)
        try:
            frame = int(record[0])
            time_s = float(record[1])
            pose = [float(c) if c.strip() else math.nan for c in record[3:10]]
            markers = int(record[10])
            residual = float(record[11]) if record[11].strip() else math.nan
        except ValueError:
            raise InputError(f"line {line_no}: a cell is not a number", path) from None
        if 0 < sum(math.isnan(v) for v in pose) < 7:
            raise InputError(f"line {line_no}: pose cells must be all filled or all empty", path)
        if not frames or frame != frames[-1]:
            if frames and frame < frames[-1]:
                raise InputError(f"line {line_no}: frame {frame} after frame {frames[-1]}", path)
            frames.append(frame)
            times.append(time_s)
        body = bodies.setdefault(record[2], len(bodies))
        key = (len(frames) - 1, body)
        if key in cells:
            raise InputError(f"line {line_no}: body {record[2]!r} twice in frame {frame}", path)
        cells[key] = (pose, markers, residual)
    f, b = len(frames), len(bodies)
    pose_array = np.full((f, b, 7), np.nan)
    markers_array = np.full((f, b), -1, np.int64)
    residual_array = np.full((f, b), np.nan)
    for (i, j), (pose, markers, residual) in cells.items():
        pose_array[i, j] = pose
        markers_array[i, j] = markers
        residual_array[i, j] = residual
    return PosesTable(
        frames=np.array(frames, np.int64),
        time_s=np.array(times, np.float64),
        bodies=tuple(bodies),
        position_mm=pose_array[:, :, :3].copy(),
        quaternion=pose_array[:, :, 3:].copy(),
        markers=markers_array,
        residual_mm=residual_array,
    )


__all__ = ["HEADER", "PoseLike", "PosesTable", "PosesWriter", "read_poses"]
