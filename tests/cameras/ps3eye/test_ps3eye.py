"""The PS3 Eye driver against a fake pyusb backend (no hardware here).

Checks the control transfers (initialisation, mode switch, controls), a frame
assembled byte-exact from the bulk stream, a torn frame detected and dropped,
and the messages for an absent camera and a missing USB permission.
"""

from __future__ import annotations

import errno

import numpy as np
import pytest

from openmocap_studio.cameras.base import CameraError
from openmocap_studio.cameras.ps3eye import UDEV_RULE, PS3EyeCamera, list_ps3eyes
from openmocap_studio.cameras.ps3eye import registers as R
from openmocap_studio.cameras.ps3eye.stream import (
    FrameAssembler,
    bayer_to_gray,
    build_payloads,
    yuyv_to_gray,
)

from .fake_usb import FakeBackend, FakePS3Eye


def _is_subsequence(needle: list, haystack: list) -> bool:
    it = iter(haystack)
    return all(item in it for item in needle)


def _yuyv(width: int, height: int, seed: int) -> tuple[bytes, np.ndarray]:
    rng = np.random.default_rng(seed)
    luma = rng.integers(0, 256, (height, width), dtype=np.uint8)
    chroma = rng.integers(0, 256, (height, width), dtype=np.uint8)
    return np.dstack([luma, chroma]).tobytes(), luma


def _camera(fake: FakePS3Eye, **kw) -> PS3EyeCamera:
    return PS3EyeCamera(backend=FakeBackend(fake), sleep=lambda s: None, **kw)


def test_init_sequence_and_controls() -> None:
    fake = FakePS3Eye()
    cam = _camera(fake, width=640, fps=60, exposure=200, gain=21)
    cam.open()
    try:
        assert not fake.kernel_driver  # gspca_ov534 was detached
        bridge, sensor = fake.bridge_writes(), fake.sensor_writes()
        # Bridge: reset, the sensor's bus address, the init table, the 640 YUYV
        # mode, the rate divider of 60 fps, and the stream on last.
        assert bridge[:3] == [*R.BRIDGE_RESET, (R.SCCB_ADDRESS, R.SENSOR_BUS_ADDRESS)]
        assert _is_subsequence(list(R.BRIDGE_INIT), bridge)
        assert _is_subsequence(list(R.BRIDGE_START[(640, "yuyv")]), bridge)
        assert (R.BRIDGE_RATE_REGISTER, 0x04) in bridge
        assert bridge[-1] == (R.STREAM_REGISTER, R.STREAM_ON)
        # Sensor: reset, the init table, the mode, the 60 fps dividers.
        assert sensor[0] == (0x12, 0x80)
        assert _is_subsequence(
            [*R.SENSOR_INIT, *R.SENSOR_START[(640, "yuyv")], (0x11, 0x00), (0x0D, 0x41)], sensor
        )
        assert cam.sensor_id == 0x7721 and cam.fps == 60.0
        # Auto gain, exposure and white balance off; gain 21 = 2x stage + 5; exposure 200.
        assert fake.sensor[R.SENSOR_COM8] & 0x07 == 0
        assert fake.sensor[R.SENSOR_AGC_CTRL] & 0x03 == 0
        assert fake.sensor[R.SENSOR_AWB_CTRL] & 0xC0 == 0
        assert fake.sensor[R.SENSOR_GAIN] == 0x35
        hi, lo = fake.sensor[R.SENSOR_EXPOSURE_HIGH], fake.sensor[R.SENSOR_EXPOSURE_LOW]
        assert (hi << 8 | lo) >> 1 == 200
        # Live controls.
        assert cam.set_control("gain", 63) == 63 and fake.sensor[R.SENSOR_GAIN] == 0xFF
        assert cam.set_control("exposure", 10) == 10 and fake.sensor[R.SENSOR_EXPOSURE_LOW] == 20
    finally:
        cam.close()
    assert fake.bridge[R.STREAM_REGISTER] == R.STREAM_OFF


def test_mode_switch_and_rates() -> None:
    fake = FakePS3Eye()
    cam = _camera(fake, width=640, fps=100)  # above the 640 maximum: 75
    cam.open()
    assert cam.fps == 75.0 and cam.resolution == (640, 480)
    cam.close()
    fake.log.clear()
    qvga = _camera(fake, width=320, fps=150)
    qvga.open()
    try:
        assert qvga.fps == 150.0 and qvga.resolution == (320, 240)
        sensor = fake.sensor_writes()
        assert _is_subsequence([*R.SENSOR_START[(320, "yuyv")], (0x11, 0x00), (0x0D, 0x41)], sensor)
        assert _is_subsequence(list(R.BRIDGE_START[(320, "yuyv")]), fake.bridge_writes())
        assert fake.bridge[R.BRIDGE_RATE_REGISTER] == 0x04
        assert qvga.set_control("fps", 187) == 187.0
        assert (fake.sensor[0x11], fake.sensor[0x0D], fake.bridge[0xE5]) == (0x01, 0x81, 0x02)
        assert qvga.set_control("fps", 1000) == 187.0  # capped at the fastest valid rate
        assert qvga.set_control("fps", 33) == 30.0
    finally:
        qvga.close()
    with pytest.raises(Exception, match="320 or 640"):
        PS3EyeCamera(width=800)


def test_frames_byte_exact_and_a_torn_frame_dropped() -> None:
    fake = FakePS3Eye()
    cam = _camera(fake, width=320, fps=100)
    frames = [_yuyv(320, 240, seed) for seed in range(4)]
    fake.queue_frame(frames[0][0], pts=1000, fid=0)
    fake.queue_frame(frames[1][0], pts=2000, fid=1, drop_last=True)  # torn: no EOF payload
    fake.queue_frame(frames[2][0], pts=3000, fid=0)
    fake.queue_frame(frames[3][0], pts=4000, fid=1)
    cam.open()
    try:
        got = [cam.read() for _ in range(3)]
        assert [f.index for f in got] == [0, 2, 3]  # the torn frame leaves a gap
        assert np.array_equal(got[0].image, frames[0][1])  # the luma, byte for byte
        assert np.array_equal(got[1].image, frames[2][1])
        assert np.array_equal(got[2].image, frames[3][1])
        assert got[0].image.dtype == np.uint8 and got[0].image.shape == (240, 320)
        assert got[0].time_s <= got[2].time_s
        assert cam.stats == {"frames": 3, "torn": 1, "lost": 0, "bad_payloads": 0}
        with pytest.raises(CameraError, match="stopped sending"):
            cam.read()  # nothing more comes: a stopped camera
    finally:
        cam.close()


def test_assembler_errors_and_lost_frames() -> None:
    size = 5000
    a = FrameAssembler(size)
    data = bytes(range(256)) * 19 + bytes(136)
    assert len(data) == size
    pay = build_payloads(data, 7, 0)
    assert len(pay) == 3 and all(p[0] == 12 for p in pay)
    assert [f.data for f in a.feed(b"".join(pay))] == [data]
    # Same FID twice in a row: a whole frame went by unseen.
    (f,) = a.feed(b"".join(build_payloads(data, 9, 0)))
    assert f.sequence == 2 and a.lost == 1
    # A payload error tears the frame; the next one is fine.
    bad = build_payloads(data, 11, 1)
    bad[1] = bad[1][:1] + bytes([bad[1][1] | R.HEADER_ERR]) + bad[1][2:]
    assert a.feed(b"".join(bad)) == [] and a.torn == 1
    # Too long (EOF after more than a frame's bytes) is torn too.
    long = build_payloads(data + b"x" * 100, 13, 0)
    assert a.feed(b"".join(long)) == [] and a.torn == 2
    # A bad header.
    assert a.feed(b"\x05" + bytes(40)) == [] and a.bad_payloads == 2
    (g,) = a.feed(b"".join(build_payloads(data, 15, 1)))
    assert g.sequence == a.frames + a.torn + a.lost - 1


def test_pixel_conversions() -> None:
    data, luma = _yuyv(8, 4, 1)
    assert np.array_equal(yuyv_to_gray(data, 8, 4), luma)
    flat = bytes([90]) * 64
    assert np.all(bayer_to_gray(flat, 8, 8) == 90)
    with pytest.raises(ValueError):
        yuyv_to_gray(b"123", 8, 4)


def test_absent_camera_and_no_permission() -> None:
    with pytest.raises(CameraError, match=r"no PS3 Eye #0.*lsusb -d 1415:2000"):
        PS3EyeCamera(backend=FakeBackend()).open()
    with pytest.raises(CameraError, match=r"no PS3 Eye #1.*1 found"):
        PS3EyeCamera(1, backend=FakeBackend(FakePS3Eye())).open()
    locked = FakePS3Eye(open_error=errno.EACCES)
    with pytest.raises(CameraError, match="no permission") as info:
        PS3EyeCamera(backend=FakeBackend(locked)).open()
    assert UDEV_RULE in str(info.value) and "udevadm" in str(info.value)
    found = list_ps3eyes(FakeBackend(FakePS3Eye(bus=2, address=9), FakePS3Eye(bus=1, address=3)))
    assert [(i.index, i.bus, i.address) for i in found] == [(0, 1, 3), (1, 2, 9)]
    assert "USB bus 1" in found[0].name


def test_bayer_mode_and_reopen_keeps_numbering() -> None:
    fake = FakePS3Eye()
    cam = _camera(fake, width=640, fps=30, pixel_format="bayer")
    rng = np.random.default_rng(5)
    raw = [rng.integers(0, 256, (480, 640), dtype=np.uint8) for _ in range(3)]
    fake.queue_frame(raw[0].tobytes(), pts=10, fid=0)
    cam.open()
    try:
        assert _is_subsequence(list(R.SENSOR_START[(640, "bayer")]), fake.sensor_writes())
        frame = cam.read()
        assert frame.index == 0
        assert np.array_equal(frame.image, bayer_to_gray(raw[0].tobytes(), 640, 480))
    finally:
        cam.close()
    # Unplugged and back: the numbering goes on (a frame torn on the way counts too).
    fake.queue_frame(raw[1].tobytes(), pts=20, fid=1, drop_last=True)
    fake.queue_frame(raw[2].tobytes(), pts=30, fid=0)
    cam.open()
    try:
        assert cam.read().index == 2
    finally:
        cam.close()
