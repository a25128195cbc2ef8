"""PS3 Eye (OV534 bridge + OV7720 sensor) over pyusb: discovery, setup, streaming.

:class:`OV534` speaks the bridge's protocol on an open pyusb device: bridge
registers by vendor control transfers, sensor registers through the bridge's
SCCB master, the initialisation and mode sequences of
:mod:`~openmocap_studio.cameras.ps3eye.registers`, and the controls a mocap rig
needs fixed (exposure, gain, auto gain / exposure / white balance off).

:class:`PS3EyeCamera` is the :class:`AbstractCamera`: it finds the camera,
claims it (detaching the Linux ``gspca_ov534`` kernel driver, which grabs it
otherwise), starts the stream and turns the bulk transfers into gray frames
(:mod:`~openmocap_studio.cameras.ps3eye.stream`). Device absent, no permission
(with the udev rule to add) and no libusb all raise CameraError with what to do.
"""

from __future__ import annotations

import contextlib
import errno
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.cameras.opencv_camera import camera_clock
from openmocap_studio.cameras.ps3eye import registers as R
from openmocap_studio.cameras.ps3eye.stream import FrameAssembler, bayer_to_gray, yuyv_to_gray
from openmocap_studio.errors import InputError
from openmocap_studio.model.frame import Frame

UDEV_RULE = (
    'SUBSYSTEM=="usb", ATTRS{idVendor}=="1415", ATTRS{idProduct}=="2000", '
    'MODE="0660", GROUP="plugdev"'
)
UDEV_HINT = (
    f"add the udev rule\n    {UDEV_RULE}\nto /etc/udev/rules.d/99-ps3eye.rules, run "
    "`sudo udevadm control --reload-rules && sudo udevadm trigger`, add yourself to the "
    "plugdev group and plug the camera in again"
)

#: How long a bulk read may wait, ms (several frame periods at the slowest rate).
BULK_TIMEOUT_MS = 1000
#: Consecutive bulk timeouts before the camera counts as stopped.
MAX_TIMEOUTS = 2
SCCB_RETRIES = 5


def supported_rates(width: int) -> list[int]:
    """Frame rates of a resolution (320 or 640 px wide), fastest first."""
    return [r[0] for r in R.RATES[width]]


def rate_entry(width: int, fps: float) -> tuple[int, int, int, int]:
    """The fastest supported rate <= ``fps`` (the slowest one if none is)."""
    table = R.RATES[width]
    for entry in table:
        if fps >= entry[0]:
            return entry
    return table[-1]


def _usb() -> Any:
    """pyusb, imported on first use (the studio runs without it)."""
    try:
        import usb.core
        import usb.util
    except ImportError:
        raise CameraError(
            "the PS3 Eye driver needs pyusb (pip install pyusb) and libusb-1.0"
        ) from None
    return usb


@dataclass(frozen=True)
class PS3EyeInfo:
    """A PS3 Eye found on the bus: ``index`` in discovery order, USB bus and address."""

    index: int
    bus: int | None
    address: int | None

    @property
    def name(self) -> str:
        return f"PS3 Eye #{self.index} (USB bus {self.bus}, address {self.address})"


def find_ps3eyes(backend: Any = None) -> list[Any]:
    """Every PS3 Eye on the USB buses (pyusb Device objects), in bus order.
    CameraError when pyusb has no libusb backend."""
    usb = _usb()
    try:
        found = usb.core.find(
            find_all=True, idVendor=R.VENDOR_ID, idProduct=R.PRODUCT_ID, backend=backend
        )
        devices = list(found) if found is not None else []
    except usb.core.NoBackendError:
        raise CameraError(
            "pyusb found no USB backend: install libusb-1.0 (apt install libusb-1.0-0)"
        ) from None
    return sorted(devices, key=lambda d: (d.bus or 0, d.address or 0))


def list_ps3eyes(backend: Any = None) -> list[PS3EyeInfo]:
    """What :func:`find_ps3eyes` found, as names for a dialog (empty when pyusb or
    libusb is missing: there is then nothing to open either)."""
    try:
        devices = find_ps3eyes(backend)
    except CameraError:
        return []
    return [PS3EyeInfo(i, d.bus, d.address) for i, d in enumerate(devices)]


class OV534:
    """The bridge protocol on an open pyusb device (``dev.ctrl_transfer``)."""

    def __init__(self, device: Any, *, sleep: Callable[[float], None] = time.sleep) -> None:
        self.device = device
        self._sleep = sleep

    # ---------------------------------------------------------------- bridge
    def write(self, register: int, value: int) -> None:
        self.device.ctrl_transfer(
            R.REQUEST_TYPE_OUT, R.REQUEST, 0x0000, register, bytes([value & 0xFF]),
            R.CONTROL_TIMEOUT_MS,
        )  # fmt: skip

    def read(self, register: int) -> int:
        data = self.device.ctrl_transfer(
            R.REQUEST_TYPE_IN, R.REQUEST, 0x0000, register, 1, R.CONTROL_TIMEOUT_MS
        )
        return int(data[0])

    def write_all(self, table: tuple[tuple[int, int], ...]) -> None:
        for register, value in table:
            self.write(register, value)

    # ---------------------------------------------------------------- sensor
    def _sccb_wait(self, what: str) -> None:
        for _ in range(SCCB_RETRIES):
            status = self.read(R.SCCB_STATUS)
            if status == 0x00:
                return
            if status == 0x04:
                break
            self._sleep(0.001)
        raise CameraError(f"PS3 Eye: the sensor did not answer ({what})")

    def sensor_write(self, register: int, value: int) -> None:
        self.write(R.SCCB_SUBADDR, register)
        self.write(R.SCCB_WRITE, value)
        self.write(R.SCCB_OPERATION, R.SCCB_OP_WRITE_3)
        self._sccb_wait(f"write 0x{register:02x}")

    def sensor_read(self, register: int) -> int:
        self.write(R.SCCB_SUBADDR, register)
        self.write(R.SCCB_OPERATION, R.SCCB_OP_WRITE_2)
        self._sccb_wait(f"address 0x{register:02x}")
        self.write(R.SCCB_OPERATION, R.SCCB_OP_READ_2)
        self._sccb_wait(f"read 0x{register:02x}")
        return self.read(R.SCCB_READ)

    def sensor_write_all(self, table: tuple[tuple[int, int], ...]) -> None:
        for register, value in table:
            self.sensor_write(register, value)

    # ------------------------------------------------------------ sequences
    def set_led(self, on: bool) -> None:
        self.write(0x21, self.read(0x21) | 0x80)
        value = self.read(0x23)
        self.write(0x23, value | 0x80 if on else value & ~0x80)
        if not on:
            self.write(0x21, self.read(0x21) & ~0x80)

    def init(self) -> int:
        """Reset the bridge and the sensor and load their initial registers;
        returns the sensor's product id (0x7721 for a PS3 Eye's OV7720)."""
        self.write_all(R.BRIDGE_RESET)
        self._sleep(0.1)
        self.write(R.SCCB_ADDRESS, R.SENSOR_BUS_ADDRESS)
        self.sensor_write(0x12, 0x80)  # sensor reset
        self._sleep(0.01)
        sensor_id = self.sensor_read(R.SENSOR_PID) << 8 | self.sensor_read(R.SENSOR_VER)
        if sensor_id >> 8 != 0x77:
            raise CameraError(
                f"PS3 Eye: unexpected sensor id 0x{sensor_id:04x} (an OV772x has 0x77xx)"
            )
        self.write_all(R.BRIDGE_INIT)
        self.set_led(True)
        self.sensor_write_all(R.SENSOR_INIT)
        self.stop()
        return sensor_id

    def start(self, width: int, pixel_format: str, fps: float) -> int:
        """Load a mode and its frame rate and start streaming; returns the rate set."""
        key = (int(width), pixel_format)
        if key not in R.BRIDGE_START:
            raise InputError(f"no PS3 Eye mode {width} px {pixel_format}", "ps3eye")
        self.write_all(R.BRIDGE_START[key])
        self.sensor_write_all(R.SENSOR_START[key])
        rate = self.set_frame_rate(width, fps)
        self.set_led(True)
        self.write(R.STREAM_REGISTER, R.STREAM_ON)
        return rate

    def stop(self) -> None:
        self.write(R.STREAM_REGISTER, R.STREAM_OFF)
        self.set_led(False)

    def set_frame_rate(self, width: int, fps: float) -> int:
        rate, r11, r0d, re5 = rate_entry(width, fps)
        self.sensor_write(0x11, r11)
        self.sensor_write(0x0D, r0d)
        self.write(R.BRIDGE_RATE_REGISTER, re5)
        return rate

    # ------------------------------------------------------------- controls
    def _sensor_bits(self, register: int, mask: int, on: bool) -> None:
        value = self.sensor_read(register)
        self.sensor_write(register, value | mask if on else value & ~mask & 0xFF)

    def set_auto_gain(self, on: bool) -> None:
        self._sensor_bits(R.SENSOR_COM8, 0x04, on)
        self._sensor_bits(R.SENSOR_AGC_CTRL, 0x03, on)

    def set_auto_exposure(self, on: bool) -> None:
        self._sensor_bits(R.SENSOR_COM8, 0x01, on)

    def set_auto_white_balance(self, on: bool) -> None:
        self._sensor_bits(R.SENSOR_COM8, 0x02, on)
        self._sensor_bits(R.SENSOR_AWB_CTRL, 0xC0, on)

    def set_gain(self, gain: int) -> None:
        """Gain 0..63: the upper two bits pick 1x/2x/4x/8x, the lower four the step."""
        gain = max(0, min(63, int(gain)))
        stage = (0x00, 0x30, 0x70, 0xF0)[gain >> 4]
        self.sensor_write(R.SENSOR_GAIN, stage | (gain & 0x0F))

    def set_exposure(self, exposure: int) -> None:
        """Exposure 0..255 (half the sensor's 16-bit AEC value)."""
        exposure = max(0, min(255, int(exposure)))
        self.sensor_write(R.SENSOR_EXPOSURE_HIGH, exposure >> 7)
        self.sensor_write(R.SENSOR_EXPOSURE_LOW, (exposure << 1) & 0xFF)


class PS3EyeCamera(AbstractCamera):
    """A PS3 Eye as a camera (see the module docstring).

    Args:
        index: which PS3 Eye (discovery order, :func:`list_ps3eyes`).
        width: 320 (up to 187 fps) or 640 (up to 75 fps); height follows.
        fps: the fastest supported rate <= this is used (:attr:`fps` says which).
        pixel_format: "yuyv" (the luma is the gray image) or "bayer" (raw, half
            the bandwidth, demosaiced to gray).
        exposure: 0..255; gain: 0..63. Auto gain, exposure and white balance are
            off (marker detection needs a fixed exposure).
        camera_id: None = ``"ps3eye<index>"``.
        backend: a pyusb backend (None = libusb; the tests pass a fake one).
    """

    def __init__(
        self,
        index: int = 0,
        *,
        width: int = 640,
        fps: float = 60.0,
        pixel_format: str = "yuyv",
        exposure: int = 120,
        gain: int = 0,
        camera_id: str | None = None,
        backend: Any = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if width not in R.RATES:
            raise InputError(f"PS3 Eye width must be 320 or 640, got {width}", "ps3eye")
        if pixel_format not in ("yuyv", "bayer"):
            raise InputError(f"pixel_format must be 'yuyv' or 'bayer', got {pixel_format!r}")
        if not fps > 0:
            raise InputError(f"fps must be positive, got {fps}", "ps3eye")
        self.index = int(index)
        self.width, self.height = int(width), int(width) * 3 // 4
        self.pixel_format = pixel_format
        self.requested_fps = float(fps)
        self._fps = float(rate_entry(self.width, fps)[0])
        self.exposure = int(exposure)
        self.gain = int(gain)
        self.camera_id = camera_id or f"ps3eye{self.index}"
        self.backend = backend
        self._sleep = sleep
        self._device: Any = None
        self._bridge: OV534 | None = None
        self._endpoint = 0x81
        self._assembler: FrameAssembler | None = None
        self._pending: list[Any] = []
        self._lock = threading.Lock()
        self._closing = False
        self._sequence_base = 0
        self.sensor_id: int | None = None

    @property
    def resolution(self) -> tuple[int, int]:
        return self.width, self.height

    @property
    def fps(self) -> float:
        return self._fps

    @property
    def frame_bytes(self) -> int:
        return self.width * self.height * (2 if self.pixel_format == "yuyv" else 1)

    @property
    def stats(self) -> dict[str, int]:
        """Stream counters: good, torn and lost frames, bad payloads."""
        a = self._assembler
        if a is None:
            return {"frames": 0, "torn": 0, "lost": 0, "bad_payloads": 0}
        return {"frames": a.frames, "torn": a.torn, "lost": a.lost, "bad_payloads": a.bad_payloads}

    # -------------------------------------------------------------- control
    def open(self) -> None:
        usb = _usb()
        with self._lock:
            self._closing = False
            if self._device is not None:
                return
            devices = find_ps3eyes(self.backend)
            if self.index >= len(devices):
                raise CameraError(
                    f"{self.camera_id}: no PS3 Eye #{self.index} (USB 1415:2000): "
                    f"{len(devices)} found; is it plugged in? `lsusb -d 1415:2000` lists them"
                )
            device = devices[self.index]
            try:
                self._claim(usb, device)
                bridge = OV534(device, sleep=self._sleep)
                self.sensor_id = bridge.init()
                self._fps = float(bridge.start(self.width, self.pixel_format, self.requested_fps))
                bridge.set_auto_gain(False)
                bridge.set_auto_white_balance(False)
                bridge.set_auto_exposure(False)
                bridge.set_gain(self.gain)
                bridge.set_exposure(self.exposure)
            except usb.core.USBError as exc:
                with contextlib.suppress(Exception):
                    usb.util.dispose_resources(device)
                if exc.errno in (errno.EACCES, errno.EPERM):
                    raise CameraError(
                        f"{self.camera_id}: no permission to use the PS3 Eye: {UDEV_HINT}"
                    ) from None
                if exc.errno in (errno.ENODEV, errno.ENOENT, errno.EPIPE):
                    raise CameraError(f"{self.camera_id}: the PS3 Eye went away ({exc})") from None
                raise CameraError(f"{self.camera_id}: USB error while starting: {exc}") from None
            self._device, self._bridge = device, bridge
            if self._assembler is not None:  # reopened: keep counting frames
                self._sequence_base += self._assembler.sequence
            self._assembler = FrameAssembler(self.frame_bytes)
            self._pending = []

    def _claim(self, usb: Any, device: Any) -> None:
        try:
            if device.is_kernel_driver_active(0):
                device.detach_kernel_driver(0)  # gspca_ov534 binds the camera on Linux
        except NotImplementedError:
            pass  # not on this platform
        device.set_configuration()
        usb.util.claim_interface(device, 0)
        cfg = device.get_active_configuration()
        for interface in cfg:
            for ep in interface:
                is_in = usb.util.endpoint_direction(ep.bEndpointAddress) == usb.util.ENDPOINT_IN
                if is_in and usb.util.endpoint_type(ep.bmAttributes) == usb.util.ENDPOINT_TYPE_BULK:
                    self._endpoint = ep.bEndpointAddress
                    return

    def set_control(self, name: str, value: float) -> float:
        """Change "exposure" (0..255), "gain" (0..63) or "fps" live; returns the value set."""
        with self._lock:
            bridge = self._bridge
            if bridge is None:
                raise CameraError(f"{self.camera_id} is not open")
            if name == "exposure":
                bridge.set_exposure(int(value))
                self.exposure = max(0, min(255, int(value)))
                return float(self.exposure)
            if name == "gain":
                bridge.set_gain(int(value))
                self.gain = max(0, min(63, int(value)))
                return float(self.gain)
            if name == "fps":
                self._fps = float(bridge.set_frame_rate(self.width, float(value)))
                return self._fps
        raise InputError(f"unknown control {name!r} (exposure, gain, fps)", "ps3eye")

    def close(self) -> None:
        usb = _usb()
        with self._lock:
            self._closing = True
            device, bridge = self._device, self._bridge
            self._device = self._bridge = None
        if device is None:
            return
        with contextlib.suppress(Exception):
            if bridge is not None:
                bridge.stop()
        with contextlib.suppress(Exception):
            usb.util.release_interface(device, 0)
        with contextlib.suppress(Exception):
            usb.util.dispose_resources(device)

    # ---------------------------------------------------------------- reading
    def read(self) -> Frame | None:
        usb = _usb()
        timeouts = 0
        while True:
            if self._pending:
                raw = self._pending.pop(0)
                break
            device, assembler = self._device, self._assembler
            if device is None or assembler is None or self._closing:
                raise CameraError(f"{self.camera_id} is not open")
            try:
                data = device.read(self._endpoint, R.BULK_TRANSFER_SIZE, BULK_TIMEOUT_MS)
            except usb.core.USBTimeoutError:
                timeouts += 1
                if timeouts >= MAX_TIMEOUTS:
                    raise CameraError(f"{self.camera_id}: the PS3 Eye stopped sending") from None
                continue
            except usb.core.USBError as exc:
                raise CameraError(f"{self.camera_id}: USB error: {exc}") from None
            self._pending.extend(assembler.feed(bytes(data)))
        arrival = camera_clock()
        if self.pixel_format == "yuyv":
            image = yuyv_to_gray(raw.data, self.width, self.height)
        else:
            image = bayer_to_gray(raw.data, self.width, self.height)
        # Frames the stream lost or tore still take their number: gaps, not shifts.
        index = self._sequence_base + raw.sequence
        return Frame(image, index, arrival, self.camera_id)
