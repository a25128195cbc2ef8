"""The messages between camera nodes and the hub (docs/nodes.md), pure: no socket.

Transport: ZeroMQ, a DEALER socket per node connected to the hub's ROUTER (the
hub learns each node's identity from its messages; replies go back on it). A
message is a ZeroMQ multipart message of two or three frames::

    [kind, header, payload?]

- ``kind``: one of :data:`KINDS`, ASCII;
- ``header``: a UTF-8 JSON object (at most :data:`MAX_HEADER_BYTES`);
- ``payload``: binary, only for ``pois`` (little-endian float64 ``(N, 4)``
  rows ``x, y, area, peak``; px, px, px, grey level: the detector's numbers
  exactly, so the hub reconstructs what ``process`` does, 32 bytes a marker)
  and ``preview`` (a JPEG or PNG of the camera image, scaled down).

Node → hub:

- ``hello`` {"version", "id", "width", "height", "fps", "frame_count" (int or
  null), "source", "node_dropped"}: sent first and again every second (with
  ``ping``), so a restarted hub learns the node again;
- ``pois`` {"index", "time_s" (the exposure on the hub's clock, s),
  "node_time_s", "n", "node_dropped"} + payload;
- ``preview`` {"index", "width", "height"} + payload;
- ``ping`` {"t0"}: the hub answers ``pong`` {"t0", "t_hub"} at once (NTP-style
  clock offset, see :class:`ClockOffset`);
- ``end`` {"last_index"}: a replayed take sent its last frame.

Hub → node:

- ``pong`` {"t0", "t_hub", "start_at"}: the answer to a ping; ``start_at`` is
  the session's start on the hub's clock (s): frame ``k`` of every node is
  exposed at ``start_at + k / fps`` (a software trigger: nodes that share it
  share frame indices; a node that joins late starts at the index due now);
- ``settings`` {"detector": {field: value}}: new detector parameters for the node.

Any message that breaks these rules (unknown kind, bad JSON, a field of the
wrong type, a payload of the wrong size, anything over the limits) raises
:class:`ProtocolError`; the hub counts and drops it.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from openmocap_studio.model.pois import POIs

PROTOCOL_VERSION = 1
KINDS = ("hello", "pois", "preview", "ping", "pong", "end", "settings")
MAX_HEADER_BYTES = 4096
#: Blobs per frame a node may send (a frame with more is a lit room, not markers).
MAX_POIS = 4096
MAX_PREVIEW_BYTES = 1 << 20
#: Whatever the hub's socket accepts at most per message, bytes (ZMQ_MAXMSGSIZE).
MAX_MESSAGE_BYTES = MAX_PREVIEW_BYTES + MAX_HEADER_BYTES
_POI_DTYPE = np.dtype("<f8")


class ProtocolError(ValueError):
    """A message that is not one of ours (see the module docstring)."""


@dataclass(frozen=True)
class Message:
    kind: str
    header: dict[str, Any]
    payload: bytes = b""


def encode(kind: str, header: dict[str, Any], payload: bytes = b"") -> list[bytes]:
    """The ZeroMQ frames of one message."""
    if kind not in KINDS:
        raise ValueError(f"unknown message kind {kind!r}")
    frames = [kind.encode("ascii"), json.dumps(header, separators=(",", ":")).encode("utf-8")]
    if payload:
        frames.append(payload)
    return frames


def decode(frames: Sequence[bytes]) -> Message:
    """One message from its ZeroMQ frames (without the ROUTER's identity frame);
    ProtocolError when it is not a valid one."""
    if not 2 <= len(frames) <= 3:
        raise ProtocolError(f"{len(frames)} frames (a message has 2 or 3)")
    try:
        kind = bytes(frames[0]).decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("the kind is not ASCII") from None
    if kind not in KINDS:
        raise ProtocolError(f"unknown kind {kind[:20]!r}")
    raw = bytes(frames[1])
    if len(raw) > MAX_HEADER_BYTES:
        raise ProtocolError(f"header of {len(raw)} bytes (at most {MAX_HEADER_BYTES})")
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ProtocolError("the header is not JSON") from None
    if not isinstance(header, dict):
        raise ProtocolError("the header is not a JSON object")
    payload = bytes(frames[2]) if len(frames) == 3 else b""
    message = Message(kind, header, payload)
    _CHECKS[kind](message)
    return message


def check_address(addr: str, *, bind: bool = False) -> str:
    """``addr`` if it is ``tcp://HOST:PORT`` (HOST a name, an IPv4 address or
    ``[IPv6]``, or ``*`` = every interface when ``bind``; PORT 1-65535), else
    InputError naming ``--hub``."""
    from openmocap_studio.errors import InputError

    example = "tcp://127.0.0.1:5600"
    text = str(addr).strip()
    if not text.startswith("tcp://"):
        raise InputError(f"{addr!r} is not tcp://HOST:PORT (e.g. {example})", "--hub")
    host, sep, port = text[len("tcp://") :].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"{addr!r} is not tcp://HOST:PORT with a port 1-65535", "--hub")
    if bind and host == "*":
        return text
    bare = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if host == "*" or not bare or any(c.isspace() or c in "/?#@" for c in bare):
        raise InputError(f"{addr!r}: {host!r} is not a host to connect to", "--hub")
    if ":" in bare and not host.startswith("["):
        raise InputError(f"{addr!r}: write an IPv6 address in brackets, tcp://[::1]:PORT", "--hub")
    return text


# ------------------------------------------------------------------ the payloads
def pois_payload(pois: POIs) -> bytes:
    """``(N, 4)`` float64 rows ``x, y, area, peak``."""
    rows = np.column_stack([pois.xy, pois.area, pois.peak]).astype(_POI_DTYPE)
    return rows.tobytes()


def pois_from(message: Message) -> POIs:
    rows = np.frombuffer(message.payload, _POI_DTYPE).reshape(-1, 4).astype(np.float64)
    return POIs(xy=rows[:, :2], area=rows[:, 2], peak=rows[:, 3])


# ------------------------------------------------------------------ validation
def _number(h: dict[str, Any], key: str, *, integer: bool = False, minimum: float | None = None):
    v = h.get(key)
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or not math.isfinite(v):
        raise ProtocolError(f'"{key}" must be a{"n integer" if integer else " number"}')
    if minimum is not None and v < minimum:
        raise ProtocolError(f'"{key}" must be >= {minimum}')
    return v


def _check_hello(m: Message) -> None:
    h = m.header
    if h.get("version") != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {h.get('version')!r} (this hub speaks 1)")
    cam_id = h.get("id")
    if not isinstance(cam_id, str) or not 0 < len(cam_id) <= 64:
        raise ProtocolError('"id" must be a camera id')
    _number(h, "width", integer=True, minimum=1)
    _number(h, "height", integer=True, minimum=1)
    _number(h, "fps", minimum=0)
    if h.get("frame_count") is not None:
        _number(h, "frame_count", integer=True, minimum=0)


def _check_pois(m: Message) -> None:
    h = m.header
    _number(h, "index", integer=True, minimum=0)
    _number(h, "time_s")
    n = _number(h, "n", integer=True, minimum=0)
    if n > MAX_POIS:
        raise ProtocolError(f"{n} POIs (at most {MAX_POIS})")
    if len(m.payload) != n * 4 * _POI_DTYPE.itemsize:
        raise ProtocolError(f"payload of {len(m.payload)} bytes for {n} POIs")
    if n and not np.all(np.isfinite(np.frombuffer(m.payload, _POI_DTYPE))):
        raise ProtocolError("POIs that are not finite numbers")


def _check_preview(m: Message) -> None:
    _number(m.header, "index", integer=True, minimum=0)
    if not 0 < len(m.payload) <= MAX_PREVIEW_BYTES:
        raise ProtocolError(f"preview of {len(m.payload)} bytes")


def _check_ping(m: Message) -> None:
    _number(m.header, "t0")


def _check_pong(m: Message) -> None:
    _number(m.header, "t0")
    _number(m.header, "t_hub")
    _number(m.header, "start_at")


def _check_end(m: Message) -> None:
    _number(m.header, "last_index", integer=True, minimum=-1)


def _check_settings(m: Message) -> None:
    if not isinstance(m.header.get("detector", {}), dict):
        raise ProtocolError('"detector" must be an object')


_CHECKS = {
    "hello": _check_hello,
    "pois": _check_pois,
    "preview": _check_preview,
    "ping": _check_ping,
    "pong": _check_pong,
    "end": _check_end,
    "settings": _check_settings,
}


# ------------------------------------------------------------------ the clock
@dataclass
class ClockOffset:
    """The hub's clock minus the node's, from ping / pong round trips (NTP-style).

    Each round trip gives ``offset = t_hub - (t0 + t1) / 2`` with an error of at
    most half its round-trip time; the estimate is the sample of the shortest
    round trip among the last ``window`` (queueing delays only ever lengthen one).
    """

    window: int = 16
    _samples: deque = field(default_factory=lambda: deque(maxlen=16))

    def add(self, t0: float, t_hub: float, t1: float) -> None:
        """A round trip: sent at node time ``t0``, the hub's time ``t_hub``, back at ``t1``."""
        rtt = t1 - t0
        if rtt < 0:
            return
        if self._samples.maxlen != self.window:
            self._samples = deque(self._samples, maxlen=self.window)
        self._samples.append((rtt, t_hub - 0.5 * (t0 + t1)))

    @property
    def known(self) -> bool:
        return bool(self._samples)

    @property
    def offset_s(self) -> float:
        """Hub time = node time + this (0 before the first round trip)."""
        return min(self._samples)[1] if self._samples else 0.0

    @property
    def error_s(self) -> float:
        """Bound on the offset's error: half the shortest round trip (inf before any)."""
        return 0.5 * min(self._samples)[0] if self._samples else math.inf
