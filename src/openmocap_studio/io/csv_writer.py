"""Marker trajectories as CSV, for spreadsheets and scripts.

Layout (comma separated, ``\\n`` line ends, UTF-8)::

    frame,time_s,LKNE_x,LKNE_y,LKNE_z,RKNE_x,RKNE_y,RKNE_z
    1,0.000000,312.500000,220.125000,1010.000000,,,
    2,0.010000,312.750000,220.000000,1010.500000,401.000000,219.750000,1011.000000

- ``frame`` counts from 1 for the first frame written and ``time_s`` is
  ``(frame - 1) / rate`` in seconds: the same numbering as the TRC writer
  (skipped indices become rows with every marker empty).
- Coordinates are in the calibration's units (mm: 6 decimals); a marker missing
  in a frame has empty cells, never zeros.
- A marker name holding a comma or a quote is quoted in the header (RFC 4180).
- The file is flushed after every row, so a killed process leaves a valid CSV.
"""

from __future__ import annotations

import csv
import io
import math
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import WRITERS
from openmocap_studio.io.trc import TextRowWriter
from openmocap_studio.model.trajectory import MarkerTrajectories

_AXES = ("_x", "_y", "_z")


@WRITERS.register("csv")
class CsvWriter(TextRowWriter):
    """Incremental CSV writer (layout in the module docstring)."""

    extension = ".csv"

    def _header(self) -> bytes:
        columns = ["frame", "time_s"]
        for name in self.names:
            columns.extend(name + axis for axis in _AXES)
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(columns)
        return buffer.getvalue().encode()

    def _row(self, number: int, time_s: float, cells: list[str]) -> bytes:
        return (",".join([str(number), f"{time_s:.6f}", *cells]) + "\n").encode()


def read_csv_trajectories(
    path: str | PathLike[str], *, rate_hz: float | None = None, units: str = "mm"
) -> MarkerTrajectories:
    """Read a CSV written by :class:`CsvWriter` into ``MarkerTrajectories``
    ``(F, M, 3)``, empty cells as NaN.

    The file has no rate field: ``rate_hz`` defaults to the rate implied by the
    first and last rows' frame and time. InputError naming the file and line for a
    wrong header, a bad cell, or a rate that cannot be told.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read ({exc})", path) from None
    lines = text.split("\n")
    header = next(csv.reader([lines[0].rstrip("\r")]), [])
    if header[:2] != ["frame", "time_s"] or (len(header) - 2) % 3:
        raise InputError("line 1: expected 'frame,time_s,<name>_x,<name>_y,<name>_z,...'", path)
    names: list[str] = []
    for i in range(2, len(header), 3):
        triple = header[i : i + 3]
        name = triple[0][:-2]
        if [c[-2:] for c in triple] != list(_AXES) or {c[:-2] for c in triple} != {name}:
            raise InputError(f"line 1: columns {triple} are not <name>_x,<name>_y,<name>_z", path)
        names.append(name)
    width = len(header)
    frames: list[int] = []
    times: list[float] = []
    rows: list[list[float]] = []
    for line_no, line in enumerate(lines[1:], start=2):
        line = line.rstrip("\r")
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != width:
            raise InputError(f"line {line_no}: {len(cells)} cells, expected {width}", path)
        try:
            frames.append(int(cells[0]))
            times.append(float(cells[1]))
            rows.append([float(c) if c.strip() else math.nan for c in cells[2:]])
        except ValueError:
            raise InputError(f"line {line_no}: a cell is not a number", path) from None
    if rate_hz is None:
        span_t = times[-1] - times[0] if times else 0.0
        span_f = frames[-1] - frames[0] if frames else 0
        if span_f <= 0 or span_t <= 0:
            raise InputError("fewer than two frames: cannot tell the frame rate", path)
        rate_hz = span_f / span_t
    xyz = np.array(rows, np.float64).reshape(len(rows), len(names), 3)
    xyz[np.any(np.isnan(xyz), axis=2)] = np.nan
    return MarkerTrajectories(
        names=names,
        xyz=xyz,
        rate_hz=float(rate_hz),
        units=units,
        first_frame=frames[0] if frames else 1,
        time_s=np.array(times, np.float64),
    )
