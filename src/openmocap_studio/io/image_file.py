"""8-bit grayscale camera frames on disk: PNG (default), binary PGM (P5), BMP, TIFF.

Files are read and written as bytes (``np.fromfile``, ``cv2.imdecode``/``cv2.imencode``),
so paths with any characters work on every platform. A binary PGM's pixels are
taken as they lie in the file, with no decoder.
"""

from __future__ import annotations

import os
import re
from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from openmocap_studio.errors import DamagedFrameError, InputError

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


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"IEND\xaeB`\x82"  # the IEND chunk's type and CRC: the last 8 bytes of a PNG
_PNM_HEADER = re.compile(rb"P5(?:\s|#[^\n]*\n)+(\d+)(?:\s|#[^\n]*\n)+(\d+)(?:\s|#[^\n]*\n)+(\d+)\s")


def _binary_pgm_layout(head: bytes) -> tuple[int, int, int, int] | None:
    """``(width, height, maxval, first pixel byte)`` of a binary PGM (P5) whose header
    is in ``head`` (the file's first bytes); None for any other file."""
    match = _PNM_HEADER.match(head) if head.startswith(b"P5") else None
    if match is None:
        return None
    width, height, maxval = (int(g) for g in match.groups())
    return width, height, maxval, match.end()


def _damage(data: np.ndarray) -> str | None:
    """Why the bytes of an image file cannot be whole, found without decoding them
    (so a truncated frame costs no decoder error messages): ``"empty file"``,
    ``"truncated: ..."``; None when they may be fine (the decoder decides).
    Checks PNG (the end chunk), binary PGM and BMP (the size their header
    gives) and TIFF (where its header puts the image directory)."""
    size = int(data.size)
    if size == 0:
        return "empty file"
    head = data[:64].tobytes()
    if head.startswith(_PNG_SIGNATURE):
        # A PNG ends with its IEND chunk (some writers append bytes after it).
        if not data[-12:].tobytes().endswith(_PNG_END) and _PNG_END not in data[-4096:].tobytes():
            return f"truncated: {size} bytes and no PNG end chunk"
        return None
    if head.startswith(b"P5"):
        layout = _binary_pgm_layout(head)
        if layout is not None:
            width, height, maxval, start = layout
            expected = start + width * height * (1 if maxval < 256 else 2)
            if size < expected:
                return f"truncated: {size} of {expected} bytes"
        return None
    if head.startswith(b"BM") and size >= 6:
        expected = int.from_bytes(head[2:6], "little")
        if size < expected:
            return f"truncated: {size} of {expected} bytes"
    elif head[:4] in (b"II*\x00", b"MM\x00*") and size >= 8:
        order = "little" if head[:2] == b"II" else "big"
        directory = int.from_bytes(head[4:8], order)  # the first image directory:
        entries = data[directory : directory + 2].tobytes()  # 2 bytes of entry count,
        end = directory + 2 + 12 * int.from_bytes(entries, order) + 4  # 12 each, a link
        if len(entries) < 2 or end > size:
            return f"truncated: {size} bytes, its image directory ends at byte {end}"
    return None


def _binary_pgm_pixels(data: np.ndarray) -> np.ndarray | None:
    """The pixels of an 8-bit binary PGM (P5, maxval < 256) whole in ``data`` (its
    file's bytes) as an ``(H, W)`` uint8 view of them; None for any other file.

    A P5 file's pixels are its bytes after the header, row by row, so nothing needs
    decoding: cv2.imdecode copies them row by row, about 5x the cost of reading
    the file (a 640x480 frame). The values are the same: OpenCV does not rescale a
    maxval below 255 either."""
    layout = _binary_pgm_layout(data[:64].tobytes())
    if layout is None:
        return None
    width, height, maxval, start = layout
    if not (0 < maxval < 256 and width > 0 and height > 0):
        return None
    if data.size < start + width * height:
        return None
    return data[start : start + width * height].reshape(height, width)


def read_gray_image(
    path: str | PathLike[str], expected_size: tuple[int, int] | None = None
) -> np.ndarray:
    """Read an 8-bit image as ``(H, W)`` uint8 gray.

    A 3-channel (BGR) or 4-channel (BGRA, alpha dropped) 8-bit image is converted to
    gray with OpenCV's luma weights. ``expected_size`` is ``(width, height)`` px.

    Raises InputError naming the file for a missing or unreadable file, a 16-bit
    or float image, an unsupported extension, or a size other than
    ``expected_size``; its subclass DamagedFrameError for a file that is there
    but cannot be decoded (empty, truncated, corrupt).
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
    reason = _damage(data)
    image = None
    if reason is None:
        image = _binary_pgm_pixels(data)
    if reason is None and image is None:
        try:
            image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            image = None
    if image is None:
        raise DamagedFrameError(reason or "corrupt image data", path)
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
