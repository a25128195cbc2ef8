"""Initial-label files (file-formats.md §3): the user's named clicks at one frame."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.io.json_file import (
    check_int,
    check_number,
    check_str,
    read_json_document,
    require_key,
    write_json_document,
)
from openmocap_studio.model.labels import InitialLabels, LabelClick

LABELS_FORMAT = "openmocap-labels"
LABELS_VERSION = 1


def read_labels(path: str | PathLike[str]) -> InitialLabels:
    """Read and validate a labels file.

    Raises InputError naming the file for a wrong format/version, a ``frame`` that is
    not an integer >= 0, ``cameras`` that is not an object of lists, an entry without
    a string ``name`` or finite ``x``/``y`` (px), or a name given twice in one camera.
    """
    path = Path(path)
    doc = read_json_document(path, LABELS_FORMAT, LABELS_VERSION)
    frame = check_int(require_key(doc, "frame", "", path), '"frame"', path, minimum=0)
    raw_cameras = require_key(doc, "cameras", "", path)
    if not isinstance(raw_cameras, dict):
        raise InputError(
            '"cameras" must be an object {"cam0": [{"name": ..., "x": ..., "y": ...}], ...}', path
        )
    cameras: dict[str, tuple[LabelClick, ...]] = {}
    for cam_id, entries in raw_cameras.items():
        where = f"camera {cam_id!r}"
        if not isinstance(entries, list):
            raise InputError(f"{where} must hold a list of clicks, got {entries!r}", path)
        clicks: list[LabelClick] = []
        for number, entry in enumerate(entries):
            what = f"{where} click #{number}"
            if not isinstance(entry, dict):
                raise InputError(f"{what} must be an object {{name, x, y}}, got {entry!r}", path)
            name = check_str(require_key(entry, "name", what, path), f"{what} name", path)
            x = check_number(require_key(entry, "x", what, path), f"{what} ({name}) x", path)
            y = check_number(require_key(entry, "y", what, path), f"{what} ({name}) y", path)
            if any(c.name == name for c in clicks):
                raise InputError(f"{where}: name {name!r} is given twice", path)
            clicks.append(LabelClick(name, x, y))
        cameras[str(cam_id)] = tuple(clicks)
    return InitialLabels(frame=frame, cameras=cameras)


def labels_document(labels: InitialLabels) -> dict[str, Any]:
    """The JSON object of ``labels``."""
    return {
        "format": LABELS_FORMAT,
        "version": LABELS_VERSION,
        "frame": int(labels.frame),
        "cameras": {
            cam_id: [{"name": c.name, "x": float(c.x), "y": float(c.y)} for c in clicks]
            for cam_id, clicks in labels.cameras.items()
        },
    }


def write_labels(labels: InitialLabels, path: str | PathLike[str]) -> None:
    """Write ``labels`` (indent 2) atomically. InputError when the folder does not
    exist, a name repeats within a camera, or a coordinate is not finite."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"folder {str(path.parent)!r} does not exist", path)
    if labels.frame < 0:
        raise InputError(f"frame must be >= 0, got {labels.frame}", path)
    for cam_id, clicks in labels.cameras.items():
        names = [c.name for c in clicks]
        if len(set(names)) != len(names):
            raise InputError(f"camera {cam_id!r}: a name is given twice ({names})", path)
    try:
        write_json_document(path, labels_document(labels))
    except ValueError as exc:  # NaN/inf coordinates
        raise InputError(f"cannot write labels ({exc})", path) from None
