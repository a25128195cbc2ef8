"""8-bit grayscale camera frames on disk: PNG (default), binary PGM (P5), BMP, TIFF.

Files are read and written through ``cv2.imdecode``/``cv2.imencode`` on bytes, so
paths with any characters work on every platform.
"""

from __future__ import annotations

import os
from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from openmocap_studio.errors import InputError

FRAME_EXTENSIONS = (".png", ".pgm", ".bmp", ".tif")
"""Frame file extensions the readers accept, in lookup order (PNG is what writers write)."""

_READ_EXTENSIONS = (*FRAME_EXTENSIONS, ".tiff")

# zlib level 1 with run-length matching and no row filter: on marker frames (mostly
# black, a few blobs) this measured 3x faster than level 1 alone and smaller
# (640x480: 0.4 ms vs 1.4 ms, OpenCV 5.1). The filter flag is missing in old OpenCV.
_PNG_FAST = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]
if hasattr(cv2, "IMWRITE_PNG_FILTER"):
    _PNG_FAST += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


def _describe_dtype(dtype: np.dtype) -> str:
    if dtype.kind == "f":
        return f"{dtype.itemsize * 8}-bit float"
    return f"{dtype.itemsize * 8}-bit"


def read_gray_image(
    path: str | PathLike[str], expected_size: tuple[int, int] | None = None
) -> np.ndarray:
    """Read an 8-bit image as ``(H, W)`` uint8 gray.

    A 3-channel (BGR) or 4-channel (BGRA, alpha dropped) 8-bit image is converted to
    gray with OpenCV's luma weights. ``expected_size`` is ``(width, height)`` px.

    Raises InputError naming the file for a missing, unreadable, 16-bit or float
    image, an unsupported extension, or a size other than ``expected_size``.
    """
    path = Path(path)
    if path.suffix.lower() not in _READ_EXTENSIONS:
        raise InputError(
            f"unsupported image type {path.suffix!r} (use {', '.join(FRAME_EXTENSIONS)})", path
        )
    try:
        data = np.fromfile(path, np.uint8)
    except FileNotFoundError:
        raise InputError("image file not found", path) from None
    except OSError as exc:
        raise InputError(f"cannot read image ({exc.strerror or exc})", path) from None
    image = None
    if data.size:
        try:
            image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            image = None
    if image is None:
        raise InputError("not a readable image (empty, truncated or corrupt)", path)
    if image.dtype != np.uint8:
        raise InputError(f"image is {_describe_dtype(image.dtype)}, expected 8-bit gray", path)
    if image.ndim == 3:
        channels = image.shape[2]
        if channels == 1:
            image = image[:, :, 0]
        elif channels == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        elif channels == 4:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
        else:
            raise InputError(f"image has {channels} channels, expected 1 (gray) or 3", path)
    if expected_size is not None:
        width, height = int(expected_size[0]), int(expected_size[1])
        if image.shape != (height, width):
            raise InputError(
                f"image is {image.shape[1]}x{image.shape[0]} px, expected {width}x{height}", path
            )
    return np.ascontiguousarray(image)


def write_gray_image(path: str | PathLike[str], image: np.ndarray, fast: bool = True) -> None:
    """Write ``image`` ``(H, W)`` uint8 losslessly, the format chosen by the extension:
    ``.png`` (zlib level 1 when ``fast``, level 6 otherwise), ``.pgm``
    (binary P5), ``.bmp`` or ``.tif``.

    The file is written under a temporary name and renamed into place, so a crash
    never leaves a truncated frame behind. ValueError for a wrong array.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in _READ_EXTENSIONS:
        raise ValueError(f"{path}: cannot write {ext!r} images (use {', '.join(FRAME_EXTENSIONS)})")
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"{path}: expected an (H, W) uint8 image, got {image.shape} {image.dtype}")
    params: list[int] = []
    if ext == ".png":
        params = _PNG_FAST if fast else [cv2.IMWRITE_PNG_COMPRESSION, 6]
    elif ext == ".pgm":
        params = [cv2.IMWRITE_PXM_BINARY, 1]
    ok, encoded = cv2.imencode(ext, np.ascontiguousarray(image), params)
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the image")
    # The temporary name does not look like a frame (``000001.tmp.png``), so readers
    # never pick up a half-written file.
    tmp = path.with_name(f"{path.stem}.tmp{ext}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(encoded.data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
