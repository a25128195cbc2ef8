"""The PS3 Eye's bulk stream → frames (pure: no USB here).

The OV534 sends the image in 2048-byte payloads, each starting with a 12-byte
UVC-style header: ``[0]`` header length (12), ``[1]`` flags (EOH, ERR, PTS, EOF,
FID), ``[2:6]`` the presentation time stamp (little endian), ``[6:12]`` the
source clock. A frame starts when the FID bit toggles or the PTS changes; it
ends at a payload with EOF, and is good only when it holds exactly
``width * height * bytes_per_pixel`` bytes.

:class:`FrameAssembler` counts what goes wrong: a *torn* frame (ended early,
too long, a payload error, or cut by the next frame's start) is dropped; a
*lost* frame is one that never started, seen when two frames in a row start
with the same FID (the bit toggles once per frame, so an odd number of frames
went by unseen).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from openmocap_studio.cameras.ps3eye.registers import (
    HEADER_EOF,
    HEADER_ERR,
    HEADER_FID,
    HEADER_PTS,
    HEADER_SIZE,
    PAYLOAD_SIZE,
)


@dataclass(frozen=True)
class RawFrame:
    """One assembled frame: ``data`` its bytes, ``pts`` the bridge's time stamp,
    ``fid`` its frame-id bit, ``sequence`` its number counting lost frames."""

    data: bytes
    pts: int
    fid: int
    sequence: int


class FrameAssembler:
    """Feed bulk transfers (:meth:`feed`), get the complete frames.

    Args:
        frame_bytes: the size of a good frame (``w * h * 2`` for YUYV, ``w * h``
            for Bayer).
        payload_size: bytes per payload (2048 on the bulk endpoint).
    """

    def __init__(self, frame_bytes: int, payload_size: int = PAYLOAD_SIZE) -> None:
        self.frame_bytes = int(frame_bytes)
        self.payload_size = int(payload_size)
        self.frames = 0  # good frames delivered
        self.torn = 0  # frames started but dropped
        self.lost = 0  # frames never seen (FID did not toggle)
        self.bad_payloads = 0
        self._buffer = bytearray()
        self._in_frame = False
        self._discarding = False
        self._pts: int | None = None
        self._fid: int | None = None

    @property
    def sequence(self) -> int:
        """Frames that went by so far (good + torn + lost)."""
        return self.frames + self.torn + self.lost

    def _tear(self) -> None:
        if self._in_frame:
            self.torn += 1
        self._in_frame = False
        self._buffer.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[RawFrame]:
        """Parse one bulk transfer (any number of whole payloads; the last one may
        be short); returns the frames it completed, in order."""
        out: list[RawFrame] = []
        view = memoryview(data)
        for start in range(0, len(view), self.payload_size):
            payload = view[start : start + self.payload_size]
            frame = self._payload(payload)
            if frame is not None:
                out.append(frame)
        return out

    def _payload(self, payload: memoryview) -> RawFrame | None:
        if len(payload) < HEADER_SIZE or payload[0] != HEADER_SIZE:
            self.bad_payloads += 1
            self._tear()
            self._discarding = True
            return None
        flags = payload[1]
        if flags & HEADER_ERR or not flags & HEADER_PTS:
            self.bad_payloads += 1
            self._tear()
            self._discarding = True
            return None
        pts = int.from_bytes(payload[2:6], "little")
        fid = flags & HEADER_FID
        body = payload[HEADER_SIZE:]
        if pts != self._pts or fid != self._fid:
            # A new frame starts: one still open was cut short.
            self._tear()
            if self._fid is not None and fid == self._fid:
                # The bit toggles every frame: an odd number of frames went by unseen.
                self.lost += 1
            self._pts, self._fid = pts, fid
            self._in_frame, self._discarding = True, False
        elif self._discarding or not self._in_frame:
            return None  # the rest of a frame already given up (or already ended)
        self._buffer += body
        if len(self._buffer) > self.frame_bytes:
            self._tear()
            self._discarding = True
            return None
        if not flags & HEADER_EOF:
            return None
        if len(self._buffer) != self.frame_bytes:
            self._tear()
            return None
        frame = RawFrame(bytes(self._buffer), pts, fid, self.sequence)
        self.frames += 1
        self._in_frame = False
        self._buffer.clear()
        return frame


def yuyv_to_gray(data: bytes, width: int, height: int) -> np.ndarray:
    """``(height, width)`` uint8: the luma (Y) bytes of a YUYV 4:2:2 frame."""
    raw = np.frombuffer(data, np.uint8)
    if raw.size != width * height * 2:
        raise ValueError(f"YUYV frame has {raw.size} bytes, expected {width * height * 2}")
    return np.ascontiguousarray(raw.reshape(height, width, 2)[:, :, 0])


def bayer_to_gray(data: bytes, width: int, height: int) -> np.ndarray:
    """``(height, width)`` uint8 gray from a raw GRBG Bayer frame (the OV7720's
    order in raw mode), demosaiced by OpenCV."""
    raw = np.frombuffer(data, np.uint8)
    if raw.size != width * height:
        raise ValueError(f"Bayer frame has {raw.size} bytes, expected {width * height}")
    # OpenCV names Bayer patterns by the second row's first two pixels: GRBG = BayerGB.
    return cv2.cvtColor(raw.reshape(height, width), cv2.COLOR_BayerGB2GRAY)


def build_payloads(
    frame: bytes, pts: int, fid: int, payload_size: int = PAYLOAD_SIZE
) -> list[bytes]:
    """The payloads the bridge sends for one frame (the inverse of the assembler:
    used by the tests' fake camera and to document the format)."""
    body = payload_size - HEADER_SIZE
    chunks = [frame[i : i + body] for i in range(0, len(frame), body)] or [b""]
    out = []
    for k, chunk in enumerate(chunks):
        flags = 0x80 | HEADER_PTS | (fid & HEADER_FID)
        if k == len(chunks) - 1:
            flags |= HEADER_EOF
        header = bytes([HEADER_SIZE, flags]) + int(pts).to_bytes(4, "little") + bytes(6)
        out.append(header + chunk)
    return out
