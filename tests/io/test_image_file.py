"""Gray frame files: formats, conversion, and the errors that name the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.image_file import read_gray_image, write_gray_image


def _ramp(h: int = 12, w: int = 20) -> np.ndarray:
    return (np.arange(h * w, dtype=np.int64).reshape(h, w) * 7 % 256).astype(np.uint8)


@pytest.mark.parametrize("ext", [".png", ".pgm", ".bmp", ".tif"])
def test_round_trip_is_lossless(tmp_path: Path, ext: str) -> None:
    image = _ramp()
    path = tmp_path / f"frame{ext}"
    write_gray_image(path, image)
    back = read_gray_image(path, expected_size=(20, 12))
    assert back.dtype == np.uint8 and back.shape == (12, 20)
    np.testing.assert_array_equal(back, image)
    assert not list(tmp_path.glob("*.tmp*")), "temporary file left behind"


def test_pgm_is_binary_p5(tmp_path: Path) -> None:
    path = tmp_path / "f.pgm"
    write_gray_image(path, _ramp())
    assert path.read_bytes().startswith(b"P5")


@pytest.mark.parametrize(
    "header",
    [b"P5\n20 12\n255\n", b"P5 20\t12 255 ", b"P5\n# made by hand\n20 12\n# max\n100\n"],
)
def test_pgm_pixels_read_as_opencv_reads_them(tmp_path: Path, header: bytes) -> None:
    # Read without decoding (the bytes after the header): any header layout, a
    # maxval below 255 not rescaled, and bytes after the pixels ignored, as OpenCV.
    image = _ramp()
    path = tmp_path / "f.pgm"
    path.write_bytes(header + image.tobytes() + b"extra")
    back = read_gray_image(path, expected_size=(20, 12))
    np.testing.assert_array_equal(back, image)
    np.testing.assert_array_equal(back, cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
    assert back.flags.c_contiguous


def test_sixteen_bit_pgm_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "deep.pgm"
    path.write_bytes(b"P5\n5 4\n65535\n" + np.full((4, 5), 1000, ">u2").tobytes())
    with pytest.raises(InputError, match=r"deep.pgm: image is 16-bit, expected 8-bit"):
        read_gray_image(path)


def test_png_fast_and_slow_both_lossless(tmp_path: Path) -> None:
    image = _ramp(64, 64)
    write_gray_image(tmp_path / "fast.png", image, fast=True)
    write_gray_image(tmp_path / "slow.png", image, fast=False)
    for name in ("fast.png", "slow.png"):
        np.testing.assert_array_equal(read_gray_image(tmp_path / name), image)


def test_colour_image_becomes_gray(data_dir: Path) -> None:
    image = read_gray_image(data_dir / "320bM5.png", expected_size=(320, 240))
    assert image.shape == (240, 320) and image.dtype == np.uint8
    bgr = cv2.imread(str(data_dir / "320bM5.png"), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(image, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    assert image.max() > 230  # the markers survive the conversion


def test_missing_file_names_it(tmp_path: Path) -> None:
    path = tmp_path / "nope.png"
    with pytest.raises(InputError, match=r"nope\.png: image file not found"):
        read_gray_image(path)


def test_sixteen_bit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "deep.png"
    cv2.imwrite(str(path), np.full((4, 5), 1000, np.uint16))
    with pytest.raises(InputError, match=r"deep.png: image is 16-bit, expected 8-bit") as exc:
        read_gray_image(path)
    assert not isinstance(exc.value, DamagedFrameError)  # readable, but wrong


def test_float_tiff_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "float.tif"
    cv2.imwrite(str(path), np.full((4, 5), 0.5, np.float32))
    with pytest.raises(InputError, match=r"float.tif: image is 32-bit float"):
        read_gray_image(path)


def test_garbage_and_empty_files_are_damaged(tmp_path: Path) -> None:
    (tmp_path / "bad.png").write_bytes(b"this is not a png")
    (tmp_path / "empty.pgm").write_bytes(b"")
    for name, why in (("bad.png", "corrupt"), ("empty.pgm", "empty file")):
        with pytest.raises(DamagedFrameError, match=rf"{name}: cannot be decoded \({why}"):
            read_gray_image(tmp_path / name)


@pytest.mark.parametrize("ext", [".png", ".pgm", ".bmp", ".tif"])
def test_truncated_file_is_damaged_not_bad_input(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"cut{ext}"
    write_gray_image(path, _ramp(48, 64))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DamagedFrameError, match=r"cut\.\w+: cannot be decoded \(truncated") as exc:
        read_gray_image(path, expected_size=(64, 48))
    error = exc.value
    assert isinstance(error, InputError)  # uncaught, still exit 2 naming the file
    assert error.path == path and error.reason.startswith("truncated")
    assert error.warning == (
        f"warning: {path}: cannot be decoded ({error.reason}), treated as a dropped frame"
    )


def test_random_bytes_are_damaged(tmp_path: Path) -> None:
    path = tmp_path / "noise.png"
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 2000, np.uint8).tobytes())
    with pytest.raises(DamagedFrameError, match=r"noise.png: cannot be decoded"):
        read_gray_image(path)


def test_png_with_bytes_after_its_end_still_reads(tmp_path: Path) -> None:
    path = tmp_path / "tail.png"
    write_gray_image(path, _ramp())
    path.write_bytes(path.read_bytes() + b"\x00" * 16)
    np.testing.assert_array_equal(read_gray_image(path), _ramp())


def test_wrong_size_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "small.png"
    write_gray_image(path, _ramp(12, 20))
    with pytest.raises(InputError, match=r"small.png: image is 20x12 px, expected 640x480") as exc:
        read_gray_image(path, expected_size=(640, 480))
    assert not isinstance(exc.value, DamagedFrameError)


def test_unknown_extension_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"frame.jpg: unsupported image type"):
        read_gray_image(tmp_path / "frame.jpg")
    with pytest.raises(ValueError, match="cannot write"):
        write_gray_image(tmp_path / "frame.jpg", _ramp())


def test_write_refuses_non_gray_arrays(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="uint8"):
        write_gray_image(tmp_path / "a.png", np.zeros((4, 4), np.uint16))
    with pytest.raises(ValueError, match="uint8"):
        write_gray_image(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8))
