"""Raw take recording: what the cameras see, into a take folder (file-formats.md §1).

:class:`TakeRecorder` is fed by the capture thread with every camera frame it
receives (:meth:`TakeRecorder.add`, which never blocks: a full queue drops the
frame and counts it) and encodes them on a small writer pool, off the camera and
capture threads (``cv2.imencode`` releases the GIL, so the pool runs in
parallel with the pipeline). Beside the images it writes, per camera:

- ``timestamps.csv`` (``index,time_s``, spec §1): each frame's own time;
- ``pois.csv`` (``index,x,y,area,peak``, docs/file-formats-extra.md): the POIs
  the live detector found in that frame, so a take can be compared with, or
  re-processed against, what was seen live;

and at the take level ``calibration.json`` and ``labels.json`` when the source
had them (so ``openmocap-studio process`` and ``open_take`` find them).

Frame indices: the recording's first frame-set slot is take frame 0, and a
frame's take index is its slot minus that origin, so a camera that lost frames
(a fault, a late frame) has files missing there, never shifted ones.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from os import PathLike
from pathlib import Path
from typing import TextIO

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.take import TakeWriter
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.pois import POIs

POIS_FILE = "pois.csv"
POIS_HEADER = "index,x,y,area,peak"
#: Frames that may wait for the pool, in seconds of the rig's total frame rate.
QUEUE_SECONDS = 1.0


@dataclasses.dataclass
class RecorderStats:
    """What a recording wrote.

    Attributes:
        path: the take folder.
        frames: frames written per camera.
        dropped: frames refused per camera because the writer pool was full.
        duplicates: frames of a camera for a take index it already had (two
            frames in one timestamp slot); the first is kept.
        errors: encoding / disk errors (the first message is kept in ``error``).
        bytes_written: image bytes on disk.
        frame_count: the take's frame count (highest index + 1).
        elapsed_s: wall time from the first frame offered to close.
    """

    path: Path
    frames: dict[str, int]
    dropped: dict[str, int]
    duplicates: dict[str, int]
    errors: int = 0
    error: str | None = None
    bytes_written: int = 0
    frame_count: int = 0
    elapsed_s: float = 0.0

    @property
    def total_frames(self) -> int:
        return sum(self.frames.values())

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())


class TakeRecorder:
    """Records raw frames and POIs of several cameras (see the module docstring).

    Args:
        path: the take folder (created; an existing non-empty one only with
            ``overwrite``).
        fps: the rig's nominal rate (take.json ``fps``).
        cameras: ``(id, width, height)`` of every camera.
        image_format: "png" (zlib level 1, RLE: lossless and small for marker
            frames) or "pgm" (binary, no compression: the fastest).
        workers: encoding threads (default 2).
        max_frames: frames (take indices) to record; later ones are ignored and
            :attr:`done` turns True.
        calibration, labels: written beside take.json (labels with their frame
            moved to take numbering; dropped when that frame is not in the take).
        on_error: called once with a message when a frame cannot be written.
    """

    def __init__(
        self,
        path: str | PathLike[str],
        fps: float,
        cameras: Sequence[tuple[str, int, int]],
        *,
        image_format: str = "png",
        workers: int = 2,
        max_frames: int | None = None,
        calibration: Calibration | None = None,
        labels: InitialLabels | None = None,
        overwrite: bool = False,
        description: str | None = None,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        if max_frames is not None and max_frames < 1:
            raise InputError(f"max_frames must be >= 1, got {max_frames}", path)
        self.writer = TakeWriter(
            path,
            fps,
            cameras,
            image_format=image_format,
            description=description,
            source="openmocap-studio live recording",
            overwrite=overwrite,
        )
        self.path = self.writer.path
        self.fps = float(fps)
        self.image_format = self.writer.image_format
        self.max_frames = max_frames
        self.calibration = calibration
        self.labels = labels
        self._ids = [c[0] for c in cameras]
        self._on_error = on_error
        self._pool = ThreadPoolExecutor(max(1, int(workers)), thread_name_prefix="TakeRecorder")
        self._lock = threading.Lock()
        self._capacity = max(16, math.ceil(QUEUE_SECONDS * self.fps * len(self._ids)))
        self._pending = 0
        self._origin: int | None = None
        self._time_origin = 0.0
        self._seen: dict[str, set[int]] = {c: set() for c in self._ids}
        self._highest = dict.fromkeys(self._ids, -1)
        self._frames = dict.fromkeys(self._ids, 0)
        self._dropped = dict.fromkeys(self._ids, 0)
        self._duplicates = dict.fromkeys(self._ids, 0)
        self._errors = 0
        self._error: str | None = None
        self._bytes = 0
        self._started: float | None = None
        self._closed = False
        self._stats: RecorderStats | None = None
        self._pois: dict[str, TextIO] = {}
        for cam in self._ids:
            handle = open(self.path / cam / POIS_FILE, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
            handle.write(POIS_HEADER + "\n")
            self._pois[cam] = handle
        if calibration is not None:
            from openmocap_studio.io.calibration_file import write_calibration

            write_calibration(calibration, self.path / "calibration.json")

    # ------------------------------------------------------------ any thread
    @property
    def origin(self) -> int | None:
        """The frame-set slot that is take frame 0 (None before the first frame)."""
        return self._origin

    @property
    def done(self) -> bool:
        """Every camera has passed ``max_frames`` (or been given its last frame)."""
        if self.max_frames is None:
            return False
        with self._lock:
            return all(h >= self.max_frames - 1 for h in self._highest.values())

    def frames_seen(self) -> int:
        """Highest take index offered by any camera + 1."""
        with self._lock:
            return max(self._highest.values()) + 1

    def add(
        self,
        camera_id: str,
        slot: int,
        image: np.ndarray,
        time_s: float,
        pois: POIs | None = None,
    ) -> bool:
        """Queue one frame (never blocks). ``slot`` is the frame-set slot (the index
        for index-synced cameras), ``time_s`` the frame's own time (s); the first
        frame given fixes the take's origin in both. False when the frame is not
        recorded: before the origin, beyond ``max_frames``, a duplicate, after
        close, or dropped because the pool is full."""
        with self._lock:
            if self._closed or camera_id not in self._seen:
                return False
            if self._origin is None:
                self._origin = int(slot)
                self._time_origin = float(time_s)
                self._started = time.perf_counter()
            index = int(slot) - self._origin
            if index < 0 or (self.max_frames is not None and index >= self.max_frames):
                if index >= 0:
                    self._highest[camera_id] = max(self._highest[camera_id], index)
                return False
            if index in self._seen[camera_id]:
                self._duplicates[camera_id] += 1
                return False
            self._highest[camera_id] = max(self._highest[camera_id], index)
            if self._pending >= self._capacity:
                self._dropped[camera_id] += 1
                return False
            self._seen[camera_id].add(index)
            self._pending += 1
            rel_time = float(time_s) - self._time_origin
            if pois is not None and len(pois):
                handle = self._pois[camera_id]
                handle.write(
                    "".join(
                        f"{index},{x!r},{y!r},{a!r},{p!r}\n"
                        for (x, y), a, p in zip(
                            pois.xy.tolist(), pois.area.tolist(), pois.peak.tolist(), strict=True
                        )
                    )
                )
        self._pool.submit(self._encode, camera_id, index, image, rel_time)
        return True

    def _encode(self, camera_id: str, index: int, image: np.ndarray, time_s: float) -> None:
        try:
            self.writer.write(camera_id, index, image, time_s)
            size = image.size
            ok = True
        except Exception as exc:  # disk full, a wrong frame: count it, keep going
            ok = False
            message = f"{self.path}: {camera_id} frame {index} not recorded: {exc}"
        with self._lock:
            self._pending -= 1
            if ok:
                self._frames[camera_id] += 1
                self._bytes += size
            else:
                self._errors += 1
                self._seen[camera_id].discard(index)
                first = self._error is None
                if first:
                    self._error = message
        if not ok and first and self._on_error is not None:
            self._on_error(message)

    def stats(self) -> RecorderStats:
        """The counts so far (final after :meth:`close`)."""
        if self._stats is not None:
            return self._stats
        with self._lock:
            return RecorderStats(
                path=self.path,
                frames=dict(self._frames),
                dropped=dict(self._dropped),
                duplicates=dict(self._duplicates),
                errors=self._errors,
                error=self._error,
                bytes_written=self._bytes,
                frame_count=self.writer.frame_count,
                elapsed_s=(time.perf_counter() - self._started) if self._started else 0.0,
            )

    def close(
        self, labels: InitialLabels | None = None, names: Sequence[str] = ()
    ) -> RecorderStats:
        """Finish every queued frame, write labels.json, mark the take complete.
        ``labels`` (source frame numbering) replaces the ones given at start;
        ``names``: the live session's marker order, which labels.json is written to
        give back (readers take names in first-seen order). Idempotent; returns the
        final :class:`RecorderStats`."""
        with self._lock:
            already, self._closed = self._closed, True
        if already:
            while self._stats is None:
                time.sleep(0.01)
            return self._stats
        self._pool.shutdown(wait=True)
        for handle in self._pois.values():
            handle.close()
        self.writer.close()
        self._write_labels(labels if labels is not None else self.labels, names)
        stats = self.stats()
        if self._started is not None:
            stats.elapsed_s = time.perf_counter() - self._started
        # Real sizes on disk (PNG is compressed): what MB/s means.
        stats.bytes_written = sum(
            f.stat().st_size
            for cam in self._ids
            for f in (self.path / cam).iterdir()
            if f.suffix == f".{self.image_format}"
        )
        self._stats = stats
        return stats

    def _write_labels(self, labels: InitialLabels | None, names: Sequence[str]) -> None:
        if labels is None or self._origin is None:
            return
        frame = labels.frame - self._origin
        if not 0 <= frame < max(self.writer.frame_count, 1):
            return
        from openmocap_studio.io.labels_file import write_labels

        rank = {n: i for i, n in enumerate(names)}
        cams = {
            c: tuple(sorted(v, key=lambda click: rank.get(click.name, len(rank))))
            for c, v in labels.cameras.items()
            if c in self._seen and v
        }
        # First-seen order over cameras is the session order when the camera that
        # names the most markers comes first.
        cams = dict(sorted(cams.items(), key=lambda item: -len(item[1])))
        if cams:
            write_labels(InitialLabels(frame, cams), self.path / "labels.json")


def read_pois(path: str | PathLike[str]) -> dict[int, POIs]:
    """A camera's ``pois.csv`` as ``{take index: POIs}`` (frames without POIs absent).
    InputError naming the file and line for a malformed one."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read POIs ({exc.strerror or exc})", path) from None
    if not lines or lines[0].replace(" ", "") != POIS_HEADER:
        raise InputError(f"line 1: expected the header {POIS_HEADER!r}", path)
    rows: dict[int, list[tuple[float, float, float, float]]] = {}
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        try:
            if len(parts) != 5:
                raise ValueError
            index = int(parts[0])
            values = tuple(float(p) for p in parts[1:])
            if index < 0:
                raise ValueError
        except ValueError:
            problem = f"line {number}: expected '{POIS_HEADER}', got {line!r}"
            raise InputError(problem, path) from None
        rows.setdefault(index, []).append(values)  # type: ignore[arg-type]
    out = {}
    for index, items in rows.items():
        a = np.asarray(items, np.float64)
        out[index] = POIs(a[:, :2], a[:, 2], a[:, 3])
    return out
