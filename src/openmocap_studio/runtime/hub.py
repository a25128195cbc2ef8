"""The hub: camera nodes' POIs over ZeroMQ, as cameras of the studio (docs/nodes.md).

:class:`NodeHub` binds a ROUTER socket (loopback unless the address says
otherwise; CURVE-authenticated with ``keys_dir``), and one thread receives every
node's messages (io/node_protocol.py): it answers pings at once (the nodes'
clock offsets), keeps each node's latest preview, and queues its frames on the
:class:`NodeCamera` of its camera id. A NodeCamera is an ordinary
:class:`~openmocap_studio.cameras.base.AbstractCamera` for the studio's
VideoController: its frames carry their POIs (no detection in the hub), a node
not there yet or silent for NODE_TIMEOUT_S is a lost camera (reopened when it
is back), a replayed take's ``end`` ends it. Bounded everywhere: the socket's
high-water mark and each camera's queue drop (and count) rather than grow;
malformed, oversized or unknown messages are dropped and counted.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.errors import InputError
from openmocap_studio.io.node_protocol import (
    MAX_MESSAGE_BYTES,
    ProtocolError,
    check_address,
    decode,
    encode,
    pois_from,
)
from openmocap_studio.model.frame import Frame

#: A node that sent nothing (not even a ping) for this long is lost, s.
NODE_TIMEOUT_S = 1.5
#: The session (frame 0 of every node) starts this long after every camera's node
#: said hello, s; or, when some never come, WAIT_FOR_NODES_S after the first did
#: (the others join the running session at the frame due then).
START_DELAY_S = 2.0
WAIT_FOR_NODES_S = 10.0
#: Frames a camera queue holds before it drops the oldest (s of frames at its rate).
QUEUE_SECONDS = 2.0
#: Messages the hub's socket queues (ZMQ_RCVHWM).
RECEIVE_HWM = 10_000


def parse_address(address: str) -> str:
    """``tcp://HOST:PORT`` to bind (``*``: every interface), checked
    (io/node_protocol.py ``check_address``)."""
    return check_address(address, bind=True)


@dataclass
class NodeStats:
    """What one node sent, for the status bar and File → Cameras…."""

    camera_id: str
    connected: bool = False
    source: str = ""
    messages: int = 0
    frames: int = 0
    bytes: int = 0
    node_dropped: int = 0
    hub_dropped: int = 0
    clock_error_ms: float = math.inf
    bytes_per_s: float = 0.0
    messages_per_s: float = 0.0
    last_seen: float = 0.0
    #: Exposure → arrival at the hub of the last frames, s (the network's share of
    #: the node-frame → 3D latency; the studio's camera → 3D latency is the rest).
    transport_s: collections.deque = field(default_factory=lambda: collections.deque(maxlen=1000))
    #: (time, bytes) of the last second's messages, and their byte sum.
    _window: collections.deque = field(default_factory=collections.deque)
    _window_bytes: int = 0

    def count(self, now: float, size: int) -> None:
        """One message of ``size`` bytes at hub time ``now``; the rates are over the
        last second."""
        self.messages += 1
        self.bytes += size
        self.last_seen = now
        self._window.append((now, size))
        self._window_bytes += size
        while now - self._window[0][0] > 1.0:
            self._window_bytes -= self._window.popleft()[1]
        self.messages_per_s = float(len(self._window))
        self.bytes_per_s = float(self._window_bytes)

    def snapshot(self) -> NodeStats:
        """A copy the hub's thread no longer changes (its deques copied at once:
        iterating the live ones while frames arrive fails)."""
        return dataclasses.replace(
            self, transport_s=self.transport_s.copy(), _window=self._window.copy()
        )


class NodeCamera(AbstractCamera):
    """One calibration camera fed by the node of the same id (see the module docstring)."""

    def __init__(self, hub: NodeHub, camera_id: str, width: int, height: int, fps: float) -> None:
        self.hub = hub
        self.camera_id = camera_id
        self._size = (int(width), int(height))
        self._fps = float(fps)
        self._cond = threading.Condition()
        self._frames: collections.deque = collections.deque(
            maxlen=max(8, int(QUEUE_SECONDS * max(fps, 1.0)))
        )
        self._ended = False
        self._closed = False
        self._black = np.zeros((height, width), np.uint8)
        self._preview = self._black
        self.stats = NodeStats(camera_id)

    # ------------------------------------------------------------ from the hub
    def _push(self, index: int, time_s: float, pois: Any) -> None:
        with self._cond:
            if len(self._frames) == self._frames.maxlen:
                self.stats.hub_dropped += 1  # the oldest goes: the studio is behind
            self._frames.append((index, time_s, pois))
            self._ended = False
            self._cond.notify()

    def _end(self) -> None:
        with self._cond:
            self._ended = True
            self._cond.notify()

    def _set_preview(self, image: np.ndarray) -> None:
        w, h = self._size
        if image.shape != (h, w):
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_NEAREST)
        self._preview = image

    def _alive(self) -> bool:
        return time.monotonic() - self.stats.last_seen < NODE_TIMEOUT_S

    # ------------------------------------------------------------ AbstractCamera
    @property
    def paced(self) -> bool:
        return True  # a node never waits for the studio: it drops and counts

    @property
    def ready_when_open(self) -> bool:
        return True  # open() succeeds only while the node is connected

    @property
    def source_name(self) -> str:
        """What File → Cameras… shows: the node's own source."""
        return f"node: {self.stats.source or '(not connected)'}"

    @property
    def resolution(self) -> tuple[int, int]:
        return self._size

    @property
    def fps(self) -> float:
        return self._fps

    def open(self) -> None:
        with self._cond:
            self._closed = False
        if not self._alive():
            raise CameraError(f"{self.camera_id}: no node connected")

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def read(self) -> Frame | None:
        """The next frame of the node; None after a replayed take's last one;
        CameraError when the node sent nothing for NODE_TIMEOUT_S (died, unplugged:
        the studio shows it lost and opens it again until the node is back)."""
        with self._cond:
            while not self._frames:
                if self._closed:
                    raise CameraError(f"{self.camera_id}: closed")
                if self._ended:
                    return None
                if not self._alive():
                    raise CameraError(f"{self.camera_id}: the node went silent")
                self._cond.wait(0.1)
            index, time_s, pois = self._frames.popleft()
        return Frame(self._preview, index, time_s, self.camera_id, pois=pois)

    def set_detector_params(self, params: Mapping[str, Any]) -> None:
        """Send new detector parameters to this camera's node."""
        self.hub.send_settings(self.camera_id, dict(params))


class NodeHub:
    """The ROUTER socket and its receiving thread (see the module docstring).

    Args:
        address: ``tcp://HOST:PORT`` to bind (``tcp://*:PORT``: every interface).
        cameras: camera id → ``(width, height)`` px of the calibration's cameras;
            nodes of other ids are refused (counted).
        fps: the rig's frame rate (Hz), for the queues until the nodes say theirs.
        keys_dir: a folder made by ``openmocap-studio keys``: the hub then accepts
            only CURVE clients whose public key is in ``keys_dir/authorized``.
    """

    def __init__(
        self,
        address: str,
        cameras: Mapping[str, tuple[int, int]],
        fps: float,
        *,
        keys_dir: str | PathLike[str] | None = None,
    ) -> None:
        import zmq

        self.address = parse_address(address)
        self.cameras = {cid: NodeCamera(self, cid, w, h, fps) for cid, (w, h) in cameras.items()}
        self.rejected = 0  # malformed, oversized, unknown kind
        self.unknown = 0  # messages of ids not in the calibration (or before a hello)
        self.start_at: float | None = None
        self._first_hello: float | None = None
        self._identities: dict[bytes, str] = {}
        self._by_camera: dict[str, bytes] = {}
        self._outbox: collections.deque = collections.deque(maxlen=256)
        self._stop = threading.Event()
        self._ctx = zmq.Context()
        self._auth = None
        sock = self._ctx.socket(zmq.ROUTER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVHWM, RECEIVE_HWM)
        sock.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        if keys_dir is not None:
            self._secure(sock, Path(keys_dir))
        try:
            sock.bind(self.address)
        except zmq.ZMQError as exc:
            sock.close()
            self._close_context()
            raise InputError(f"cannot listen at {self.address}: {exc}", "--hub") from None
        self._sock = sock
        self._thread = threading.Thread(target=self._run, name="NodeHub", daemon=True)
        self._thread.start()

    def _secure(self, sock: Any, keys: Path) -> None:
        import zmq.auth
        from zmq.auth.thread import ThreadAuthenticator

        secret = keys / "hub.key_secret"
        authorized = keys / "authorized"
        if not secret.is_file() or not authorized.is_dir():
            raise InputError(
                f"needs hub.key_secret and authorized/ (make them with `openmocap-studio keys "
                f"{keys}`)",
                keys,
            )
        public, private = zmq.auth.load_certificate(str(secret))
        self._auth = ThreadAuthenticator(self._ctx)
        self._auth.start()
        self._auth.configure_curve(domain="*", location=str(authorized))
        sock.curve_secretkey = private
        sock.curve_publickey = public
        sock.curve_server = True

    # ------------------------------------------------------------ control
    def send_settings(self, camera_id: str, detector: dict[str, Any]) -> None:
        """Queue new detector parameters for the node of ``camera_id`` (sent by the
        hub's thread: a zmq socket belongs to one thread)."""
        self._outbox.append((camera_id, encode("settings", {"detector": detector})))

    def stats(self) -> dict[str, NodeStats]:
        now = time.monotonic()
        for cam in self.cameras.values():
            cam.stats.connected = now - cam.stats.last_seen < NODE_TIMEOUT_S
        return {cid: cam.stats.snapshot() for cid, cam in self.cameras.items()}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for cam in self.cameras.values():
            cam.close()
        with contextlib.suppress(Exception):
            self._sock.close()
        self._close_context()

    def _close_context(self) -> None:
        if self._auth is not None:
            with contextlib.suppress(Exception):
                self._auth.stop()
        with contextlib.suppress(Exception):
            self._ctx.term()

    # ------------------------------------------------------------ the thread
    def _run(self) -> None:
        import zmq

        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        while not self._stop.is_set():
            self._flush_outbox()
            if not poller.poll(50):
                continue
            for _ in range(1000):  # a burst, then look at the stop flag again
                try:
                    frames = self._sock.recv_multipart(zmq.NOBLOCK, copy=True)
                except zmq.Again:
                    break
                except zmq.ZMQError:
                    if self._stop.is_set():
                        return
                    self.rejected += 1
                    continue
                self._handle(frames)

    def _flush_outbox(self) -> None:
        import zmq

        while self._outbox:
            camera_id, frames = self._outbox.popleft()
            identity = self._by_camera.get(camera_id)
            if identity is not None:
                with contextlib.suppress(zmq.ZMQError):
                    self._sock.send_multipart([identity, *frames], zmq.NOBLOCK)

    def _decide_start(self, now: float) -> None:
        """Frame 0 of the session: once every camera's node is here (or the wait is
        over), so that nodes started one after the other still share frame 0."""
        if self.start_at is not None or not self._by_camera:
            return
        if self._first_hello is None:
            self._first_hello = now
        if len(self._by_camera) == len(self.cameras) or now - self._first_hello > WAIT_FOR_NODES_S:
            self.start_at = now + START_DELAY_S

    def _handle(self, frames: Sequence[bytes]) -> None:
        import zmq

        now = time.monotonic()
        if len(frames) < 2:
            self.rejected += 1
            return
        identity, body = frames[0], frames[1:]
        try:
            msg = decode(body)
        except ProtocolError:
            self.rejected += 1
            return
        size = sum(len(f) for f in body)
        if msg.kind == "hello":
            cam = self.cameras.get(msg.header["id"])
            if cam is None:
                self.unknown += 1
                return
            old = self._by_camera.get(cam.camera_id)
            if old is not None and old != identity:
                self._identities.pop(old, None)  # a restarted node: its new socket
            self._identities[identity] = cam.camera_id
            self._by_camera[cam.camera_id] = identity
            cam.stats.source = str(msg.header.get("source", ""))[:200]
            cam.stats.node_dropped = int(msg.header.get("node_dropped", 0) or 0)
            if msg.header.get("clock_error_ms") is not None:
                with contextlib.suppress(TypeError, ValueError):
                    cam.stats.clock_error_ms = float(msg.header["clock_error_ms"])
            cam.stats.count(now, size)
            self._decide_start(now)
            return
        if msg.kind == "ping":
            cam_id = self._identities.get(identity)
            if cam_id is not None:
                self.cameras[cam_id].stats.count(now, size)
            self._decide_start(now)
            if self.start_at is None:
                return  # no pong before the session's start is known: nodes wait
            reply = encode(
                "pong", {"t0": msg.header["t0"], "t_hub": now, "start_at": self.start_at}
            )
            with contextlib.suppress(zmq.ZMQError):
                self._sock.send_multipart([identity, *reply], zmq.NOBLOCK)
            return
        cam_id = self._identities.get(identity)
        if cam_id is None:
            self.unknown += 1  # frames before a hello (the next hello comes within 1 s)
            return
        cam = self.cameras[cam_id]
        cam.stats.count(now, size)
        if msg.kind == "pois":
            cam.stats.frames += 1
            cam.stats.node_dropped = int(msg.header.get("node_dropped", 0) or 0)
            start = self.start_at if self.start_at is not None else 0.0
            exposed = float(msg.header["time_s"])
            cam.stats.transport_s.append(now - exposed)
            cam._push(int(msg.header["index"]), exposed - start, pois_from(msg))
        elif msg.kind == "preview":
            image = cv2.imdecode(np.frombuffer(msg.payload, np.uint8), cv2.IMREAD_GRAYSCALE)
            if image is None:
                self.rejected += 1
            else:
                cam._set_preview(image)
        elif msg.kind == "end":
            cam._end()
        else:  # pong / settings are the hub's own messages
            self.rejected += 1
