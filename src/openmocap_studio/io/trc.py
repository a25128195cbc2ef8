"""TRC files (Motion Analysis translational format, file-formats.md §4).

Layout written (tab separated, ``\\n`` line ends; ``""`` is an empty cell)::

    PathFileType  4  (X/Y/Z)  <file name>
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame
        OrigNumFrames                                    (one line, wrapped here)
    100  100  "       151"  41  mm  100  1  "       151"
    Frame#  Time  LKNE  ""  ""  RKNE  ""  ""
    ""  ""  X1  Y1  Z1  X2  Y2  Z2
    1  0.000000  12.500000  ...          (one row per frame, frame numbers from 1)

NumFrames and OrigNumFrames are fixed-width fields (10 characters, padded with
spaces as OpenSim's own files are) that the writer rewrites in place after every
frame, so the file is complete and true whenever the process dies. A marker
missing in a frame has three empty cells, never zeros.

:class:`TextRowWriter` holds what the TRC and CSV writers share: frame
numbering (row 1 is the first frame written; skipped indices become empty
rows), name mapping, missing cells and per-frame flushing.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import BinaryIO

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import WRITERS, AbstractOutputWriter, skipped_indices
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories

TRC_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)
_COUNT_WIDTH = 10  # "       151": wide enough for 9,999,999,999 frames


def coordinate_decimals(units: str) -> int:
    """Decimals written per coordinate: 6 for mm (1 nm), 9 for metres or unitless,
    so values round-trip far below 1e-4 mm."""
    return 6 if units == "mm" else 9


def format_rate(rate_hz: float) -> str:
    """``100`` -> ``"100"``, ``59.94`` -> ``"59.94"`` (no float noise)."""
    return f"{rate_hz:.10g}"


# --------------------------------------------------------------------- reading
def _read_lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except IsADirectoryError:
        raise InputError("is a folder, expected a TRC file", path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:  # files from old Windows tools
        text = data.decode("latin-1")
    text = text.lstrip("\ufeff")
    return [line.rstrip("\r") for line in text.split("\n")]


def _parse_number(cell: str, what: str, line_no: int, path: Path) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise InputError(f"line {line_no}: {what} {cell.strip()!r} is not a number", path) from None
    if not math.isfinite(value):
        raise InputError(f"line {line_no}: {what} is {cell.strip()!r}", path)
    return value


def _declared_frames(header: dict[str, str]) -> int | None:
    """NumFrames from the header (``"       151"`` -> 151), None if absent or not a number."""
    try:
        return int(header.get("NumFrames", ""))
    except ValueError:
        return None


def read_trc(path: str | PathLike[str], *, zeros_as_missing: bool = False) -> MarkerTrajectories:
    """Read a TRC file into ``MarkerTrajectories`` ``(F, M, 3)`` in the file's units
    and axes (no axis conversion).

    Tolerates what real files do: trailing tabs, padded numbers, a negative start
    time, ragged header lines, blank lines, missing values as empty cells (NaN).
    ``zeros_as_missing`` turns markers at exactly (0, 0, 0) into NaN (how some
    tools wrote gaps). ``first_frame`` is the first row's Frame#; ``time_s`` the
    Time column. InputError naming the file and line for a malformed file.
    """
    path = Path(path)
    lines = _read_lines(path)
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise InputError("line 1: not a TRC file (expected 'PathFileType')", path)
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    header = {k: (values[i] if i < len(values) else "") for i, k in enumerate(keys) if k}
    rate_text = header.get("DataRate") or header.get("CameraRate")
    if not rate_text:
        raise InputError("lines 2-3: no DataRate in the header", path)
    rate = _parse_number(rate_text, "DataRate", 3, path)
    if rate <= 0:
        raise InputError(f"line 3: DataRate must be positive, got {rate_text}", path)
    units = header.get("Units") or ""
    if not units:
        raise InputError("lines 2-3: no Units in the header", path)

    label_cells = lines[3].split("\t")
    if not label_cells or label_cells[0].strip() != "Frame#":
        raise InputError(f"line 4: expected 'Frame#', got {label_cells[0].strip()!r}", path)
    names = [cell.strip() for cell in label_cells[2:] if cell.strip()]
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InputError(f"line 4: marker {name!r} appears twice", path)
        seen.add(name)
    declared = header.get("NumMarkers")
    if declared:
        try:
            n_declared = int(float(declared))
        except ValueError:
            raise InputError(f"line 3: NumMarkers {declared!r} is not a number", path) from None
        if n_declared != len(names):
            raise InputError(
                f"line 3 says NumMarkers {n_declared} but line 4 names {len(names)} markers", path
            )
    m = len(names)
    width = 2 + 3 * m

    data = lines[5:]
    if (
        data
        and data[-1].strip()
        and _declared_frames(header) == sum(1 for d in data if d.strip()) - 1
    ):
        # The last row has no newline and the header does not count it: TrcWriter
        # updates NumFrames only after a row is complete, so this row was being
        # written when the process died (it may hold half a number).
        data = data[:-1]
    frames: list[int] = []
    times: list[float] = []
    rows: list[list[float]] = []
    axes = ("X", "Y", "Z")
    for line_no, line in enumerate(data, start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        frame_value = _parse_number(cells[0], "Frame#", line_no, path)
        if frame_value != int(frame_value):
            raise InputError(f"line {line_no}: Frame# {cells[0].strip()!r} is not whole", path)
        if len(cells) < 2 or not cells[1].strip():
            raise InputError(f"line {line_no}: no Time", path)
        times.append(_parse_number(cells[1], "Time", line_no, path))
        frames.append(int(frame_value))
        if len(cells) < width:
            cells = cells + [""] * (width - len(cells))
        row: list[float] = []
        for c in range(2, width):
            cell = cells[c]
            if cell.strip():
                what = f"{names[(c - 2) // 3]} {axes[(c - 2) % 3]}"
                row.append(_parse_number(cell, what, line_no, path))
            else:
                row.append(math.nan)
        rows.append(row)

    xyz = np.array(rows, np.float64).reshape(len(rows), m, 3)
    # A marker with some coordinates empty is not a position: all three become NaN.
    partial = np.any(np.isnan(xyz), axis=2)
    xyz[partial] = np.nan
    if zeros_as_missing:
        xyz[np.all(xyz == 0.0, axis=2)] = np.nan
    return MarkerTrajectories(
        names=names,
        xyz=xyz,
        rate_hz=rate,
        units=units,
        first_frame=frames[0] if frames else 1,
        time_s=np.array(times, np.float64),
    )


# --------------------------------------------------------------------- writing
class TextRowWriter(AbstractOutputWriter):
    """An incremental text writer of one row per frame (TRC, CSV).

    Rows are numbered from 1 for the first frame written: row = ``index -
    first_index + 1``, time = ``(index - first_index) / rate_hz``. Indices must
    increase; indices skipped (a frame missing everywhere) become rows with every
    marker empty, so rows stay continuous. Every row is flushed to the OS at once
    and :meth:`_after_row` runs (TRC uses it to keep its header counts true).
    """

    def __init__(self) -> None:
        self.path: Path | None = None
        self.names: tuple[str, ...] = ()
        self.rate_hz = 0.0
        self.units = "mm"
        self.rows_written = 0
        self._file: BinaryIO | None = None
        self._closed = False
        self._first_index: int | None = None
        self._last_index: int | None = None
        self._decimals = 6
        self._mapping: dict[tuple[str, ...], np.ndarray] = {}

    # ------------------------------------------------------------- subclasses
    @abstractmethod
    def _header(self) -> bytes:
        """Everything before the first row."""

    @abstractmethod
    def _row(self, number: int, time_s: float, cells: list[str]) -> bytes:
        """One row: its 1-based ``number``, time and the 3M coordinate cells."""

    def _after_row(self) -> None:
        """Called after each row is flushed."""

    def _check_name(self, name: str) -> None:
        """Raise InputError when ``name`` cannot be written in this format."""
        if not name.strip() or any(ch in name for ch in "\t\r\n"):
            raise InputError(f"marker name {name!r} is empty or has a tab/newline", self.path)

    # -------------------------------------------------------------- the API
    def open(
        self, path: str | PathLike[str], names: Sequence[str], rate_hz: float, units: str = "mm"
    ) -> None:
        """Create (truncate) ``path`` and write the header. InputError when its folder
        does not exist, a name repeats or cannot be written, or the rate is not > 0."""
        if self._file is not None or self._closed:
            raise ValueError(f"{type(self).__name__} is already open (one file per writer)")
        path = Path(path)
        self.path = path
        if not path.parent.is_dir():
            raise InputError(f"folder {str(path.parent)!r} does not exist", path)
        if path.is_dir():
            raise InputError("is a folder, expected a file name", path)
        names = tuple(str(n) for n in names)
        for name in names:
            self._check_name(name)
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise InputError(f"marker names repeat: {dupes}", path)
        if isinstance(rate_hz, bool) or not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"frame rate must be positive, got {rate_hz!r}", path)
        if not units or any(ch in units for ch in "\t\r\n,"):
            raise InputError(f"bad units {units!r}", path)
        self.names, self.rate_hz, self.units = names, float(rate_hz), units
        self._decimals = coordinate_decimals(units)
        try:
            self._file = open(path, "wb")  # noqa: SIM115 (kept open across frames)
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror or exc})", path) from None
        self._file.write(self._header())
        self._file.flush()

    def write_frame(self, reconstruction: Reconstruction) -> None:
        """Append the frame ``reconstruction.index`` (after empty rows for any skipped
        index). ValueError when the writer is not open or the index does not increase."""
        if self._file is None:
            raise ValueError(f"{type(self).__name__} is not open")
        index = int(reconstruction.index)
        empty = [""] * (3 * len(self.names))
        for skipped in skipped_indices(self.path, self._last_index, index):
            self._file.write(self._numbered_row(skipped, empty))
        if self._first_index is None:
            self._first_index = index
        self._file.write(self._numbered_row(index, self._cells(reconstruction)))
        self._last_index = index
        self.rows_written = index - self._first_index + 1
        self._file.flush()
        self._after_row()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._closed = True

    # --------------------------------------------------------------- helpers
    def _numbered_row(self, index: int, cells: list[str]) -> bytes:
        offset = index - self._first_index  # type: ignore[operator]
        return self._row(offset + 1, offset / self.rate_hz, cells)

    def _cells(self, reconstruction: Reconstruction) -> list[str]:
        """3M cells in the writer's name order; a marker missing (or not in the
        reconstruction, or not finite) gives three empty cells."""
        positions = self._mapping.get(reconstruction.names)
        if positions is None:
            lookup = {n: i for i, n in enumerate(reconstruction.names)}
            positions = np.array([lookup.get(n, -1) for n in self.names], np.int64)
            self._mapping[reconstruction.names] = positions
        # One gather and one finiteness test for every marker, then plain Python
        # floats: formatting numpy scalars one by one cost ~9 µs a marker.
        xyz = np.asarray(reconstruction.xyz, np.float64).reshape(-1, 3)
        rows = np.full((len(positions), 3), np.nan)
        known = positions >= 0
        rows[known] = xyz[positions[known]]
        shown = np.isfinite(rows).all(axis=1)
        fmt = f"%.{self._decimals}f"
        cells: list[str] = []
        for point, ok in zip(rows.tolist(), shown.tolist(), strict=True):
            if ok:
                cells.extend((fmt % point[0], fmt % point[1], fmt % point[2]))
            else:
                cells.extend(("", "", ""))
        return cells


@WRITERS.register("trc")
class TrcWriter(TextRowWriter):
    """TRC writer (file-formats.md §4), incremental: after every frame the file is a
    valid TRC of the frames so far, NumFrames and OrigNumFrames included."""

    extension = ".trc"

    def __init__(self) -> None:
        super().__init__()
        self._count_offsets: tuple[int, int] = (0, 0)

    def _header(self) -> bytes:
        assert self.path is not None
        rate = format_rate(self.rate_hz)
        line1 = f"PathFileType\t4\t(X/Y/Z)\t{self.path.name}\n".encode()
        line2 = ("\t".join(TRC_KEYS) + "\n").encode()
        before_first = f"{rate}\t{rate}\t".encode()
        between = f"\t{len(self.names)}\t{self.units}\t{rate}\t1\t".encode()
        start = len(line1) + len(line2)
        first = start + len(before_first)
        second = first + _COUNT_WIDTH + len(between)
        self._count_offsets = (first, second)
        line3 = before_first + self._count() + between + self._count() + b"\n"
        labels = ["Frame#", "Time"]
        for name in self.names:
            labels.extend((name, "", ""))
        axes = ["", ""]
        for i in range(1, len(self.names) + 1):
            axes.extend((f"X{i}", f"Y{i}", f"Z{i}"))
        line4 = ("\t".join(labels) + "\n").encode()
        line5 = ("\t".join(axes) + "\n").encode()
        return line1 + line2 + line3 + line4 + line5

    def _count(self) -> bytes:
        return f"{self.rows_written:>{_COUNT_WIDTH}d}".encode()

    def _row(self, number: int, time_s: float, cells: list[str]) -> bytes:
        return ("\t".join([str(number), f"{time_s:.6f}", *cells]) + "\n").encode()

    def _after_row(self) -> None:
        # Rewrite the two counts in place (same width), then go back to the end.
        assert self._file is not None
        count = self._count()
        for offset in self._count_offsets:
            self._file.seek(offset)
            self._file.write(count)
        self._file.seek(0, 2)
        self._file.flush()


def write_trc(trajectories: MarkerTrajectories, path: str | PathLike[str]) -> None:
    """Write whole trajectories as a TRC (through :class:`TrcWriter`; rows are
    renumbered from 1, times from 0)."""
    names = tuple(trajectories.names)
    nan = np.full(len(names), np.nan)
    with TrcWriter() as writer:
        writer.open(path, names, trajectories.rate_hz, trajectories.units)
        for i, xyz in enumerate(trajectories.xyz):
            writer.write_frame(Reconstruction(i, i / trajectories.rate_hz, names, xyz, nan))
