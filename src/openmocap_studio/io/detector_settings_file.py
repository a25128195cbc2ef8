"""The detector settings a take was captured with: ``detector.json`` beside ``take.json``.

Optional (spec §1's files stay as they are); the studio's take recorder writes
it, ``process``, ``calibrate`` and the studio's ``--take`` read it, so a take is
re-detected the way it was seen live (docs/file-formats-extra.md)::

    {"format": "openmocap-detector-settings", "version": 1,
     "detector": "threshold-cc",
     "params": {"threshold": "auto", "min_area": "auto", "max_area": "auto", ...},
     "cameras": {"cam0": {"threshold": 128, "min_area": 2.0, "max_area": 140.0}, ...}}

``params`` are the detector's parameters as configured ("auto" where chosen from
the images); ``cameras`` the values each camera ran with (px areas).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.io.json_file import (
    check_number,
    check_str,
    read_json_document,
    require_key,
    write_json_document,
)

DETECTOR_SETTINGS_FILE = "detector.json"
DETECTOR_SETTINGS_FORMAT = "openmocap-detector-settings"
DETECTOR_SETTINGS_VERSION = 1
#: The per-camera values a recording keeps (what a detector ran with).
CAMERA_FIELDS = ("threshold", "min_area", "max_area")


@dataclass(frozen=True)
class RecordedDetector:
    """``name`` (registry), ``params`` (field → value, "auto" allowed) and, per
    camera id, the ``threshold`` / ``min_area`` / ``max_area`` (px) in effect."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    cameras: dict[str, dict[str, float]] = field(default_factory=dict)


def detector_settings_path(take_dir: str | PathLike[str]) -> Path:
    """Where a take folder (or its take.json) keeps its detector settings."""
    path = Path(take_dir)
    folder = path.parent if path.name == "take.json" or path.is_file() else path
    return folder / DETECTOR_SETTINGS_FILE


def read_detector_settings(take_dir: str | PathLike[str]) -> RecordedDetector | None:
    """The take's recorded detector settings; None when it has none. InputError
    naming the file when it is there but not valid."""
    path = detector_settings_path(take_dir)
    if not path.exists():
        return None
    doc = read_json_document(path, DETECTOR_SETTINGS_FORMAT, DETECTOR_SETTINGS_VERSION)
    name = check_str(require_key(doc, "detector", "", path), '"detector"', path)
    params = doc.get("params", {})
    if not isinstance(params, dict):
        raise InputError('"params" must be an object {field: value}', path)
    raw = doc.get("cameras", {})
    if not isinstance(raw, dict):
        raise InputError('"cameras" must be an object {camera id: {...}}', path)
    cameras: dict[str, dict[str, float]] = {}
    for cam_id, values in raw.items():
        if not isinstance(values, dict):
            raise InputError(f'"cameras"."{cam_id}" must be an object', path)
        entry: dict[str, float] = {}
        for key in CAMERA_FIELDS:
            if key in values:
                what = f'"cameras"."{cam_id}"."{key}"'
                number = check_number(values[key], what, path)
                if number < 0 or (key == "threshold" and (number > 255 or number != int(number))):
                    raise InputError(f"{what} is out of range: {values[key]!r}", path)
                entry[key] = int(number) if key == "threshold" else number
        cameras[str(cam_id)] = entry
    return RecordedDetector(name, dict(params), cameras)


def write_detector_settings(take_dir: str | PathLike[str], recorded: RecordedDetector) -> Path:
    """Write (atomically) the take's detector settings; returns the file's path."""
    path = detector_settings_path(take_dir)
    write_json_document(
        path,
        {
            "format": DETECTOR_SETTINGS_FORMAT,
            "version": DETECTOR_SETTINGS_VERSION,
            "detector": recorded.name,
            "params": dict(recorded.params),
            "cameras": {cid: dict(v) for cid, v in recorded.cameras.items()},
        },
    )
    return path
