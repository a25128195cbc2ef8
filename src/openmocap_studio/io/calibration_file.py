"""Calibration files (file-formats.md §2).

``Calibration.extra`` round-trips the optional keys: ``"created"`` (ISO 8601
string), ``"camera_rms_reprojection_px"`` (``{camera id: px}``, written as each
camera's ``"rms_reprojection_px"``) and any other top-level key the file had
(written back when it is JSON-serialisable).
"""

from __future__ import annotations

import json
import math
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from openmocap_studio.errors import InputError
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
from openmocap_studio.model.calibration import UNITS, Calibration
from openmocap_studio.model.camera_model import CameraModel

CALIBRATION_FORMAT = "openmocap-calibration"
CALIBRATION_VERSION = 1
CAMERA_RMS_KEY = "camera_rms_reprojection_px"
_TOP_KEYS = {"format", "version", "units", "cameras", "rms_reprojection_px", "method"}


def _numbers(value: object, shape: tuple[int, ...], what: str, source: Path) -> np.ndarray:
    """A JSON (nested) list of finite numbers of exactly ``shape``."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            f"{what} must be numbers of shape {shape}, got {value!r}", source
        ) from None
    if array.shape != shape or isinstance(value, bool):
        raise InputError(f"{what} must have shape {shape}, got {array.shape}", source)
    if not np.all(np.isfinite(array)):
        raise InputError(f"{what} has non-finite values", source)
    return array


def _read_camera(raw: object, number: int, source: Path) -> tuple[CameraModel, float | None]:
    if not isinstance(raw, dict):
        raise InputError(f"camera #{number} must be an object {{...}}, got {raw!r}", source)
    cam_id = check_str(
        require_key(raw, "id", f"camera #{number}", source), f'camera #{number} "id"', source
    )
    where = f"camera {cam_id!r}"
    width = check_int(require_key(raw, "width", where, source), f"{where} width", source, 1)
    height = check_int(require_key(raw, "height", where, source), f"{where} height", source, 1)
    K = _numbers(require_key(raw, "K", where, source), (3, 3), f"{where} K", source)
    dist_raw = raw.get("dist", [])
    if not isinstance(dist_raw, list) or len(dist_raw) > 5:
        raise InputError(
            f"{where} dist must be a list of up to 5 numbers [k1, k2, p1, p2, k3], "
            f"got {dist_raw!r}",
            source,
        )
    dist = _numbers(dist_raw, (len(dist_raw),), f"{where} dist", source)
    R = _numbers(require_key(raw, "R", where, source), (3, 3), f"{where} R", source)
    t = _numbers(require_key(raw, "t", where, source), (3,), f"{where} t", source)
    try:
        model = CameraModel(cam_id, width, height, K, dist, R, t)
    except ValueError as exc:
        raise InputError(f"{where}: {exc}", source) from None
    rms = raw.get("rms_reprojection_px")
    if rms is not None:
        rms = check_number(rms, f"{where} rms_reprojection_px", source)
    return model, rms


def read_calibration(path: str | PathLike[str]) -> Calibration:
    """Read and validate a calibration file.

    Raises InputError naming the file for a wrong format/version, units other than
    mm/m/unitless, no cameras, duplicate ids, and per camera a missing key, a K that
    is singular or not ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, more than 5
    distortion numbers, an R that is not a rotation, a t that is not 3 numbers, or
    a bad width/height.
    """
    path = Path(path)
    doc = read_json_document(path, CALIBRATION_FORMAT, CALIBRATION_VERSION)
    units = require_key(doc, "units", "", path)
    if units not in UNITS:
        raise InputError(f'"units" must be one of {", ".join(UNITS)}, got {units!r}', path)
    raw_cameras = require_key(doc, "cameras", "", path)
    if not isinstance(raw_cameras, list) or not raw_cameras:
        raise InputError('"cameras" must be a non-empty list of cameras', path)
    cameras: list[CameraModel] = []
    camera_rms: dict[str, float] = {}
    for number, raw in enumerate(raw_cameras):
        model, rms = _read_camera(raw, number, path)
        if any(c.id == model.id for c in cameras):
            raise InputError(f"camera id {model.id!r} appears twice", path)
        cameras.append(model)
        if rms is not None:
            camera_rms[model.id] = rms
    rms_total = doc.get("rms_reprojection_px")
    if rms_total is not None:
        rms_total = check_number(rms_total, '"rms_reprojection_px"', path)
    method = optional_str(doc, "method", path)
    optional_str(doc, "created", path)  # validated; kept in extra with the other keys
    extra: dict[str, Any] = {k: v for k, v in doc.items() if k not in _TOP_KEYS}
    if camera_rms:
        extra[CAMERA_RMS_KEY] = camera_rms
    return Calibration(tuple(cameras), units, rms_total, method, extra)


def _list(array: np.ndarray) -> list:
    return np.asarray(array, np.float64).tolist()


def calibration_document(calibration: Calibration) -> dict[str, Any]:
    """The JSON object of ``calibration`` (``created`` defaults to now)."""
    extra = dict(calibration.extra)
    camera_rms = extra.pop(CAMERA_RMS_KEY, None) or {}
    doc: dict[str, Any] = {
        "format": CALIBRATION_FORMAT,
        "version": CALIBRATION_VERSION,
        "units": calibration.units,
    }
    rms = calibration.rms_reprojection_px
    if rms is not None and math.isfinite(rms):
        doc["rms_reprojection_px"] = float(rms)
    if calibration.method is not None:
        doc["method"] = calibration.method
    doc["created"] = str(extra.pop("created", None) or now_iso8601())
    for key, value in extra.items():
        if key in _TOP_KEYS:
            continue
        try:  # other engineers' optional keys survive when they are plain JSON
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError):
            continue
        doc[key] = value
    cameras = []
    for cam in calibration.cameras:
        entry: dict[str, Any] = {
            "id": cam.id,
            "width": cam.width,
            "height": cam.height,
            "K": _list(cam.K),
            "dist": _list(cam.dist),
            "R": _list(cam.R),
            "t": _list(cam.t),
        }
        cam_rms = camera_rms.get(cam.id)
        if cam_rms is not None and math.isfinite(cam_rms):
            entry["rms_reprojection_px"] = float(cam_rms)
        cameras.append(entry)
    doc["cameras"] = cameras
    return doc


def write_calibration(calibration: Calibration, path: str | PathLike[str]) -> None:
    """Write ``calibration`` as the spec's JSON (indent 2), atomically (tmp + rename).
    InputError when the folder of ``path`` does not exist."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"folder {str(path.parent)!r} does not exist", path)
    write_json_document(path, calibration_document(calibration))
