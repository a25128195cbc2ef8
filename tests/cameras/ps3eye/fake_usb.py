"""A fake pyusb backend holding a simulated PS3 Eye (OV534 bridge + OV7720 sensor).

It implements pyusb's ``IBackend``, so the driver runs through the real
``usb.core`` code (find, configuration, control and bulk transfers). The bridge
keeps its registers and drives the sensor's through the SCCB registers like the
chip does; every transfer is logged for the tests to check. Bulk reads serve
the transfers queued with :meth:`FakePS3Eye.queue_frame` once streaming is on.
"""

from __future__ import annotations

import array
import errno
from collections import deque
from dataclasses import dataclass, field
from types import SimpleNamespace

import usb.backend
import usb.core

from openmocap_studio.cameras.ps3eye import registers as R
from openmocap_studio.cameras.ps3eye.stream import build_payloads

BULK_EP = 0x81


@dataclass
class FakePS3Eye:
    """The simulated camera: ``log`` holds ("bridge", reg, value) for every bridge
    register write and ("sensor", reg, value) for every SCCB sensor write."""

    bus: int = 1
    address: int = 5
    bridge: dict[int, int] = field(default_factory=dict)
    sensor: dict[int, int] = field(default_factory=lambda: {R.SENSOR_PID: 0x77, R.SENSOR_VER: 0x21})
    log: list[tuple[str, int, int]] = field(default_factory=list)
    transfers: deque = field(default_factory=deque)
    kernel_driver: bool = True
    open_error: int | None = None  # errno raised by open_device (e.g. EACCES)
    _latched: int = 0

    @property
    def streaming(self) -> bool:
        return self.bridge.get(R.STREAM_REGISTER) == R.STREAM_ON

    def write(self, reg: int, value: int) -> None:
        self.bridge[reg] = value
        self.log.append(("bridge", reg, value))
        if reg == R.SCCB_OPERATION:
            if self.bridge.get(R.SCCB_ADDRESS) != R.SENSOR_BUS_ADDRESS:
                self.bridge[R.SCCB_STATUS] = 0x04  # nobody at that bus address
                return
            sub = self.bridge.get(R.SCCB_SUBADDR, 0)
            if value == R.SCCB_OP_WRITE_3:
                value_w = self.bridge.get(R.SCCB_WRITE, 0)
                self.sensor[sub] = value_w
                self.log.append(("sensor", sub, value_w))
            elif value == R.SCCB_OP_WRITE_2:
                self._latched = sub
            elif value == R.SCCB_OP_READ_2:
                self.bridge[R.SCCB_READ] = self.sensor.get(self._latched, 0)
            self.bridge[R.SCCB_STATUS] = 0x00

    def read(self, reg: int) -> int:
        return self.bridge.get(reg, 0)

    def bridge_writes(self) -> list[tuple[int, int]]:
        sccb = {R.SCCB_SUBADDR, R.SCCB_WRITE, R.SCCB_OPERATION}
        return [(r, v) for kind, r, v in self.log if kind == "bridge" and r not in sccb]

    def sensor_writes(self) -> list[tuple[int, int]]:
        return [(r, v) for kind, r, v in self.log if kind == "sensor"]

    def queue_frame(
        self, frame: bytes, pts: int, fid: int, *, drop_last: bool = False, per_transfer: int = 8
    ) -> None:
        """Queue one frame as the bridge sends it: payloads grouped into bulk
        transfers of ``per_transfer`` payloads (the last one short). ``drop_last``
        loses the frame's final payload (a torn frame)."""
        payloads = build_payloads(frame, pts, fid)
        if drop_last:
            payloads = payloads[:-1]
        for i in range(0, len(payloads), per_transfer):
            self.transfers.append(b"".join(payloads[i : i + per_transfer]))


class FakeBackend(usb.backend.IBackend):
    """pyusb backend over :class:`FakePS3Eye` s."""

    def __init__(self, *cameras: FakePS3Eye) -> None:
        self.cameras = list(cameras)

    def enumerate_devices(self):
        return iter(self.cameras)

    def get_device_descriptor(self, dev):
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0,
            bDeviceProtocol=0, bMaxPacketSize0=64, idVendor=R.VENDOR_ID, idProduct=R.PRODUCT_ID,
            bcdDevice=0x0100, iManufacturer=1, iProduct=2, iSerialNumber=0, bNumConfigurations=1,
            address=dev.address, bus=dev.bus, port_number=1, port_numbers=(1,), speed=3,
        )  # fmt: skip

    def get_configuration_descriptor(self, dev, config):
        return SimpleNamespace(
            bLength=9, bDescriptorType=2, wTotalLength=32, bNumInterfaces=1,
            bConfigurationValue=1, iConfiguration=0, bmAttributes=0x80, bMaxPower=250,
            extra_descriptors=[],
        )  # fmt: skip

    def get_interface_descriptor(self, dev, intf, alt, config):
        if intf != 0 or alt != 0:
            raise IndexError
        return SimpleNamespace(
            bLength=9, bDescriptorType=4, bInterfaceNumber=0, bAlternateSetting=0,
            bNumEndpoints=1, bInterfaceClass=0xFF, bInterfaceSubClass=0, bInterfaceProtocol=0,
            iInterface=0, extra_descriptors=[],
        )  # fmt: skip

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config):
        if ep != 0:
            raise IndexError
        return SimpleNamespace(
            bLength=7, bDescriptorType=5, bEndpointAddress=BULK_EP, bmAttributes=0x02,
            wMaxPacketSize=512, bInterval=0, bRefresh=0, bSynchAddress=0, extra_descriptors=[],
        )  # fmt: skip

    def open_device(self, dev):
        if dev.open_error is not None:
            raise usb.core.USBError("Access denied (insufficient permissions)", -3, dev.open_error)
        return dev

    def close_device(self, dev_handle):
        pass

    def set_configuration(self, dev_handle, config_value):
        dev_handle.configuration = config_value

    def get_configuration(self, dev_handle):
        return getattr(dev_handle, "configuration", 1)

    def claim_interface(self, dev_handle, intf):
        if dev_handle.kernel_driver:
            raise usb.core.USBError("Resource busy", -6, errno.EBUSY)

    def release_interface(self, dev_handle, intf):
        pass

    def is_kernel_driver_active(self, dev_handle, intf):
        return dev_handle.kernel_driver

    def detach_kernel_driver(self, dev_handle, intf):
        dev_handle.kernel_driver = False

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        assert bRequest == R.REQUEST and wValue == 0, (bmRequestType, bRequest, wValue)
        if bmRequestType == R.REQUEST_TYPE_OUT:
            assert len(data) == 1
            dev_handle.write(wIndex, data[0])
            return 1
        assert bmRequestType == R.REQUEST_TYPE_IN and len(data) == 1
        data[0] = dev_handle.read(wIndex)
        return 1

    def bulk_read(self, dev_handle, ep, intf, buff, timeout):
        assert ep == BULK_EP
        if not dev_handle.streaming or not dev_handle.transfers:
            raise usb.core.USBTimeoutError("Operation timed out", -7, errno.ETIMEDOUT)
        chunk = dev_handle.transfers.popleft()
        assert len(chunk) <= len(buff)
        buff[: len(chunk)] = array.array("B", chunk)
        return len(chunk)
