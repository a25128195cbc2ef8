"""Take folders (file-formats.md §1): ``take.json`` plus one folder of frames per camera.

Reading: :func:`read_take` validates ``take.json``; :func:`read_frame` loads one
frame (None for a dropped frame: a missing file, or one that cannot be decoded
when the caller takes damaged frames as dropped).

Writing: :class:`TakeWriter` records frames from several camera threads. It keeps
``take.json`` true while recording (rewritten atomically about every second of
frames) and marks it with the optional key ``"complete": false`` until
:meth:`TakeWriter.close`; :func:`read_take` scans the camera folders of an
incomplete take, so a recording cut short by a crash still shows every frame
whose file was written.
"""

from __future__ import annotations

import math
import operator
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import numpy as np

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.image_file import FRAME_EXTENSIONS, read_gray_image, write_gray_image
from openmocap_studio.io.json_file import (
    check_int,
    check_number,
    check_str,
    now_iso8601,
    optional_str,
    read_json_document,
    require_key,
    write_json_document,
)

TAKE_FORMAT = "openmocap-take"
TAKE_VERSION = 1
TAKE_FILE = "take.json"
TIMESTAMPS_FILE = "timestamps.csv"
TIMESTAMPS_HEADER = "index,time_s"

# A frame file: the index with at least 6 digits (``f"{i:06d}"`` grows past 999999).
_FRAME_NAME = re.compile(r"^(\d{6,})\.(png|pgm|bmp|tif)$")
_FRAME_TMP_NAME = re.compile(r"^\d{6,}\.tmp\.(png|pgm|bmp|tif)$")


@dataclass(frozen=True)
class TakeCamera:
    """One camera of a take: ``width`` x ``height`` px frames in ``folder`` (relative to
    the take folder); ``timestamps`` is the relative path of its ``timestamps.csv``."""

    id: str
    width: int
    height: int
    folder: str
    timestamps: str | None = None


@dataclass(frozen=True)
class TakeInfo:
    """A take folder as described by its ``take.json``.

    Attributes:
        path: the take folder (holding ``take.json``).
        fps: nominal frames per second.
        frame_count: frame indices run ``0 .. frame_count - 1``; a camera may lack
            some of them (dropped frames).
        cameras: in file order.
        complete: False for a recording that was never closed (its frame count was
            recovered from the files present).
    """

    path: Path
    fps: float
    frame_count: int
    cameras: tuple[TakeCamera, ...]
    description: str | None = None
    created: str | None = None
    source: str | None = None
    complete: bool = True
    _timestamps: dict[str, dict[int, float]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _extension: dict[str, str] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def json_path(self) -> Path:
        return self.path / TAKE_FILE

    @property
    def ids(self) -> list[str]:
        return [c.id for c in self.cameras]

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.fps

    def camera(self, camera_id: str) -> TakeCamera:
        """The camera with this id; KeyError (listing the ids) otherwise."""
        for cam in self.cameras:
            if cam.id == camera_id:
                return cam
        raise KeyError(f"take {self.path} has no camera {camera_id!r} (cameras: {self.ids})")

    def __contains__(self, camera_id: object) -> bool:
        return any(c.id == camera_id for c in self.cameras)

    def frame_path(self, camera_id: str, index: int) -> Path | None:
        """The file of frame ``index`` (the first of ``.png .pgm .bmp .tif`` that
        exists), or None when there is none: that camera dropped the frame."""
        cam = self.camera(camera_id)
        if index < 0:
            return None
        folder = self.path / cam.folder
        stem = f"{int(index):06d}"
        # Try the extension this camera used last time first: one stat per frame.
        last = self._extension.get(camera_id)
        for ext in (last, *FRAME_EXTENSIONS) if last else FRAME_EXTENSIONS:
            candidate = folder / (stem + ext)
            if candidate.is_file():
                self._extension[camera_id] = ext
                return candidate
        return None

    def timestamps(self, camera_id: str) -> dict[int, float]:
        """``{index: time_s}`` of one camera: the rows of its ``timestamps.csv`` when
        the take has one, else ``index / fps`` for every index below ``frame_count``."""
        cached = self._timestamps.get(camera_id)
        if cached is None:
            cam = self.camera(camera_id)
            if cam.timestamps is None:
                cached = {i: i / self.fps for i in range(self.frame_count)}
            else:
                cached = read_timestamps(self.path / cam.timestamps, cut=not self.complete)
            self._timestamps[camera_id] = cached
        return dict(cached)


def read_timestamps(path: str | PathLike[str], *, cut: bool = False) -> dict[int, float]:
    """Parse a ``timestamps.csv`` (header ``index,time_s``) into ``{index: time_s}``.

    ``cut``: the file is from a recording that was never closed; a last line
    without its newline is the row the recorder was writing when it died (perhaps
    half a number) and is dropped. Anything malformed raises InputError naming the
    file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("timestamps file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read timestamps ({exc})", path) from None
    lines = text.split("\n")
    if cut and len(lines) == 1:
        return {}  # killed before the header line was complete
    if lines[0].strip().replace(" ", "") != TIMESTAMPS_HEADER:
        raise InputError(
            f"line 1: expected the header {TIMESTAMPS_HEADER!r}, got {lines[0]!r}", path
        )
    if cut and len(lines) > 1 and lines[-1]:
        lines.pop()  # the writer ends every row with a newline: this one was cut
    out: dict[int, float] = {}
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            index, time_s = int(parts[0]), float(parts[1])
            if index < 0 or not math.isfinite(time_s):
                raise ValueError
        except ValueError:
            raise InputError(
                f"line {number}: expected 'index,time_s' with index >= 0, got {line!r}", path
            ) from None
        out[index] = time_s
    return out


def _take_paths(path: str | PathLike[str]) -> tuple[Path, Path]:
    """(take folder, take.json) from either of them."""
    path = Path(path)
    if path.is_file() or path.suffix.lower() == ".json":
        return path.parent, path
    return path, path / TAKE_FILE


def _scan_max_index(folder: Path) -> int:
    """Highest frame index with a file in ``folder``, -1 if none."""
    best = -1
    try:
        with os.scandir(folder) as entries:
            for entry in entries:
                match = _FRAME_NAME.match(entry.name)
                if match:
                    best = max(best, int(match[1]))
    except OSError:
        pass
    return best


def read_take(path: str | PathLike[str]) -> TakeInfo:
    """Read and validate a take (the folder or its ``take.json``).

    Raises InputError naming ``take.json`` for a missing or garbled file, a wrong
    ``format`` or ``version``, ``fps <= 0``, a negative ``frame_count``, no cameras,
    duplicate camera ids, a bad width/height, or a camera folder or timestamps file
    that does not exist. Unknown keys are ignored.
    """
    folder, json_path = _take_paths(path)
    doc = read_json_document(json_path, TAKE_FORMAT, TAKE_VERSION)
    fps = check_number(require_key(doc, "fps", "", json_path), '"fps"', json_path, positive=True)
    frame_count = check_int(
        require_key(doc, "frame_count", "", json_path), '"frame_count"', json_path, minimum=0
    )
    raw_cameras = require_key(doc, "cameras", "", json_path)
    if not isinstance(raw_cameras, list) or not raw_cameras:
        raise InputError('"cameras" must be a non-empty list of cameras', json_path)
    complete = doc.get("complete", True)
    if not isinstance(complete, bool):
        raise InputError(f'"complete" must be true or false, got {complete!r}', json_path)

    cameras: list[TakeCamera] = []
    for number, raw in enumerate(raw_cameras):
        where = f"camera #{number}"
        if not isinstance(raw, dict):
            raise InputError(f"{where} must be an object {{...}}, got {raw!r}", json_path)
        cam_id = check_str(require_key(raw, "id", where, json_path), f'{where} "id"', json_path)
        where = f"camera {cam_id!r}"
        if any(c.id == cam_id for c in cameras):
            raise InputError(f"camera id {cam_id!r} appears twice", json_path)
        width = check_int(
            require_key(raw, "width", where, json_path), f"{where} width", json_path, minimum=1
        )
        height = check_int(
            require_key(raw, "height", where, json_path), f"{where} height", json_path, minimum=1
        )
        cam_folder = check_str(
            require_key(raw, "folder", where, json_path), f"{where} folder", json_path
        )
        if not (folder / cam_folder).is_dir():
            raise InputError(f"{where}: folder {cam_folder!r} does not exist", json_path)
        timestamps = raw.get("timestamps")
        if timestamps is not None:
            timestamps = check_str(timestamps, f"{where} timestamps", json_path)
            if not (folder / timestamps).is_file():
                raise InputError(
                    f"{where}: timestamps file {timestamps!r} does not exist", json_path
                )
        cameras.append(TakeCamera(cam_id, width, height, cam_folder, timestamps))

    if not complete:
        # A recorder that died wrote frames after its last take.json update.
        highest = max(_scan_max_index(folder / c.folder) for c in cameras)
        frame_count = max(frame_count, highest + 1)
    return TakeInfo(
        path=folder,
        fps=fps,
        frame_count=frame_count,
        cameras=tuple(cameras),
        description=optional_str(doc, "description", json_path),
        created=optional_str(doc, "created", json_path),
        source=optional_str(doc, "source", json_path),
        complete=complete,
    )


def read_frame(
    take: TakeInfo,
    camera_id: str,
    index: int,
    *,
    on_damaged: Callable[[DamagedFrameError], object] | None = None,
) -> np.ndarray | None:
    """Frame ``index`` of one camera as ``(H, W)`` uint8, or None when its file is
    missing (a dropped frame).

    A file that cannot be decoded (truncated, corrupt) is a dropped frame too
    (file-formats.md §1) when ``on_damaged`` is given: it gets the
    :class:`DamagedFrameError` (to warn) and the frame reads as None. Without
    ``on_damaged`` (strict) the DamagedFrameError is raised. InputError naming the
    file for a frame of the wrong size or bit depth, or one that cannot be read.
    """
    path = take.frame_path(camera_id, index)
    if path is None:
        return None
    cam = take.camera(camera_id)
    try:
        return read_gray_image(path, expected_size=(cam.width, cam.height))
    except DamagedFrameError as exc:
        exc.camera_id, exc.index = camera_id, int(index)
        if on_damaged is None:
            raise
        on_damaged(exc)
        return None


def warn_damaged(error: DamagedFrameError) -> None:
    """The default report of a damaged frame: its one-line warning on stderr."""
    print(error.warning, file=sys.stderr, flush=True)


def _take_document(
    fps: float,
    frame_count: int,
    cameras: Sequence[TakeCamera],
    *,
    complete: bool,
    description: str | None,
    created: str | None,
    source: str | None,
) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "format": TAKE_FORMAT,
        "version": TAKE_VERSION,
        "fps": float(fps),
        "frame_count": int(frame_count),
        "cameras": [],
    }
    for cam in cameras:
        entry: dict[str, Any] = {
            "id": cam.id,
            "width": cam.width,
            "height": cam.height,
            "folder": cam.folder,
        }
        if cam.timestamps is not None:
            entry["timestamps"] = cam.timestamps
        doc["cameras"].append(entry)
    for key, value in (("description", description), ("created", created), ("source", source)):
        if value is not None:
            doc[key] = value
    doc["complete"] = complete
    return doc


class TakeWriter:
    """Records a take folder, frame by frame, from any number of threads.

    ``cameras`` are ``(id, width, height)``; each camera's frames go to the folder
    named by its id as ``<index:06d>.png`` (or ``.pgm`` with ``image_format="pgm"``,
    faster to encode for live recording). ``take.json`` is written at once
    (``frame_count`` 0) and rewritten atomically by :meth:`flush`, by :meth:`close`
    and by :meth:`write` about every ``flush_interval_s`` seconds or every ``fps``
    frames, with ``frame_count`` = highest index written + 1. A camera's
    ``timestamps.csv`` is started with the first frame given a ``time_s``.

    A folder that exists and is not empty is refused unless ``overwrite=True``;
    then only the old take's files (take.json, frame files, timestamps.csv in the
    camera folders) are deleted, nothing else.
    """

    def __init__(
        self,
        path: str | PathLike[str],
        fps: float,
        cameras: Sequence[tuple[str, int, int]],
        *,
        image_format: str = "png",
        description: str | None = None,
        source: str | None = None,
        overwrite: bool = False,
        fast: bool = True,
        flush_interval_s: float = 1.0,
    ) -> None:
        self.path = Path(path)
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
            raise InputError(f"fps must be a positive number, got {fps!r}", self.path)
        if not math.isfinite(fps):
            raise InputError(f"fps must be finite, got {fps!r}", self.path)
        self.fps = float(fps)
        self.image_format = image_format.lower().lstrip(".")
        if self.image_format not in ("png", "pgm"):
            raise InputError(
                f"image_format must be 'png' or 'pgm', got {image_format!r}", self.path
            )
        if not cameras:
            raise InputError("a take needs at least one camera", self.path)
        self._cameras: dict[str, TakeCamera] = {}
        for spec in cameras:
            try:
                cam_id, width, height = spec
            except (TypeError, ValueError):
                raise InputError(
                    f"cameras must be (id, width, height) tuples, got {spec!r}", self.path
                ) from None
            if (
                not isinstance(cam_id, str)
                or not cam_id.strip()
                or cam_id in (".", "..")
                or any(ch in cam_id for ch in "/\\:")
            ):
                raise InputError(f"camera id {cam_id!r} cannot name a folder", self.path)
            if cam_id in self._cameras:
                raise InputError(f"camera id {cam_id!r} appears twice", self.path)
            if int(width) <= 0 or int(height) <= 0:
                raise InputError(f"camera {cam_id!r}: bad size {width}x{height}", self.path)
            self._cameras[cam_id] = TakeCamera(cam_id, int(width), int(height), cam_id)
        self.description = description
        self.source = source
        self.fast = fast
        self.flush_interval_s = float(flush_interval_s)
        self.created = now_iso8601()

        self._prepare_folder(overwrite)
        for cam in self._cameras.values():
            (self.path / cam.folder).mkdir(exist_ok=True)

        self._lock = threading.Lock()
        self._closed = False
        self._max_index = -1
        self._count_at_flush = 0
        self._last_flush = time.monotonic()
        self._timestamp_files: dict[str, TextIO] = {}
        self._write_json(complete=False)

    # ------------------------------------------------------------------ setup
    def _prepare_folder(self, overwrite: bool) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise InputError("exists and is not a folder", self.path)
        if self.path.is_dir() and any(self.path.iterdir()):
            if not overwrite:
                raise InputError(
                    "take folder exists and is not empty (choose a new folder or overwrite it)",
                    self.path,
                )
            self._remove_old_take()
        self.path.mkdir(parents=True, exist_ok=True)

    def _remove_old_take(self) -> None:
        folders = {cam.folder for cam in self._cameras.values()}
        extra_files: set[Path] = set()
        try:  # the old take's own camera folders and timestamps files, if it reads
            old = read_take(self.path)
            folders.update(c.folder for c in old.cameras)
            extra_files.update(self.path / c.timestamps for c in old.cameras if c.timestamps)
        except InputError:
            pass
        root = self.path.resolve()
        for name in folders:
            folder = (self.path / name).resolve()
            if root not in folder.parents or not folder.is_dir():
                continue
            for entry in folder.iterdir():
                if entry.is_file() and (
                    _FRAME_NAME.match(entry.name)
                    or _FRAME_TMP_NAME.match(entry.name)
                    or entry.name == TIMESTAMPS_FILE
                ):
                    entry.unlink()
        for file in extra_files:
            if root in file.resolve().parents:
                file.unlink(missing_ok=True)
        (self.path / TAKE_FILE).unlink(missing_ok=True)

    # ---------------------------------------------------------------- writing
    @property
    def frame_count(self) -> int:
        """Highest index written + 1."""
        return self._max_index + 1

    @property
    def camera_ids(self) -> list[str]:
        return list(self._cameras)

    def write(
        self, camera_id: str, index: int, image: np.ndarray, time_s: float | None = None
    ) -> None:
        """Write frame ``index`` (>= 0) of ``camera_id``: ``image`` ``(H, W)`` uint8 of
        the camera's size; ``time_s`` seconds from the take start goes to its
        ``timestamps.csv``. Safe to call from several threads at once."""
        if self._closed:
            raise ValueError(f"{self.path}: TakeWriter is closed")
        cam = self._cameras.get(camera_id)
        if cam is None:
            raise InputError(
                f"unknown camera {camera_id!r} (cameras: {list(self._cameras)})", self.path
            )
        index = operator.index(index)
        if index < 0:
            raise InputError(f"frame index must be >= 0, got {index}", self.path)
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.shape != (cam.height, cam.width):
            raise InputError(
                f"camera {camera_id!r} frame {index}: expected a ({cam.height}, {cam.width}) "
                f"uint8 image, got {image.shape} {image.dtype}",
                self.path,
            )
        if time_s is not None and not math.isfinite(time_s):
            raise InputError(f"camera {camera_id!r} frame {index}: time_s {time_s}", self.path)
        # Encode outside the lock: cv2 releases the GIL, so cameras encode in parallel.
        file = self.path / cam.folder / f"{index:06d}.{self.image_format}"
        write_gray_image(file, image, fast=self.fast)
        with self._lock:
            if self._closed:
                raise ValueError(f"{self.path}: TakeWriter is closed")
            new_reference = False
            if time_s is not None:
                new_reference = self._append_timestamp(cam, index, float(time_s))
            self._max_index = max(self._max_index, index)
            due = (
                new_reference
                or self.frame_count - self._count_at_flush >= self.fps
                or time.monotonic() - self._last_flush >= self.flush_interval_s
            )
            if due:
                self._write_json(complete=False)

    def _append_timestamp(self, cam: TakeCamera, index: int, time_s: float) -> bool:
        """Append a row; True when this started the camera's timestamps file."""
        handle = self._timestamp_files.get(cam.id)
        started = handle is None
        if handle is None:
            relative = f"{cam.folder}/{TIMESTAMPS_FILE}"
            handle = open(self.path / relative, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
            handle.write(TIMESTAMPS_HEADER + "\n")
            self._timestamp_files[cam.id] = handle
            self._cameras[cam.id] = TakeCamera(cam.id, cam.width, cam.height, cam.folder, relative)
        handle.write(f"{index},{time_s!r}\n")
        handle.flush()
        return started

    def _write_json(self, *, complete: bool) -> None:
        doc = _take_document(
            self.fps,
            self.frame_count,
            list(self._cameras.values()),
            complete=complete,
            description=self.description,
            created=self.created,
            source=self.source,
        )
        write_json_document(self.path / TAKE_FILE, doc)
        self._count_at_flush = self.frame_count
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Make everything written so far durable in ``take.json`` and timestamps."""
        with self._lock:
            if self._closed:
                return
            for handle in self._timestamp_files.values():
                handle.flush()
            self._write_json(complete=False)

    def close(self) -> None:
        """Finish the take (``"complete": true``). Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for handle in self._timestamp_files.values():
                handle.close()
            self._write_json(complete=True)

    def __enter__(self) -> TakeWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
