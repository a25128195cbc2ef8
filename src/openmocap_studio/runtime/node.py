"""A camera node: one camera → its POI detector → POIs sent to the hub over ZeroMQ.

``openmocap-studio node`` (spec §6, docs/nodes.md) runs one :class:`NodeRunner`
per camera, on the hub's machine or another one next to the camera. The wire
protocol is io/node_protocol.py: a DEALER socket connected to the hub's ROUTER;
``hello`` + ``ping`` first and every second (a restarted hub learns the node
again), ``pois`` per frame, a small ``preview`` about 4 times a second, ``end``
after a replayed take's last frame; the hub answers ``pong`` (clock offset and the
session's ``start_at``) and may send ``settings``.

Two threads, so that neither the camera nor the clock waits for the other:

- the *I/O thread* (the caller of :meth:`NodeRunner.run`) owns the ZeroMQ
  sockets: it answers the hub at once (a pong is timed when it arrives, not when
  a frame is done), sends hellos and pings, and forwards the frames' messages
  with ``NOBLOCK``: when the hub is slow or gone a frame is dropped and counted
  (``node_dropped``), never queued beyond the high-water mark (about 1 s of
  frames) and never blocking the camera;
- the *camera thread* reads or renders frames, detects, and hands the encoded
  messages to the I/O thread over an inproc socket.

Pacing (a software trigger shared by every node of a session): frame ``k`` is
exposed at hub time ``start_at + k / fps``, i.e. node time ``start_at + k / fps -
offset``. A replayed take (:class:`~openmocap_studio.cameras.replay.ReplayCamera`)
reads frame ``k`` of its camera, a synthetic camera renders frame ``k``; a node
that starts (or a hub that restarts) after ``start_at`` begins at the index due
now. A live camera (OpenCV/V4L2, PS3 Eye) is read as it delivers: its frames
keep their own index and are timed by their arrival, mapped to the hub's clock.

Pure: no Qt. Sockets and threads end with :meth:`NodeRunner.run`.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import zmq

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.errors import InputError
from openmocap_studio.io import node_protocol as proto
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.detection.take_settings import detector_for_camera

#: hello + ping period, s (spec: every second).
HELLO_INTERVAL_S = 1.0
#: Previews per second (a camera pane's thumbnail, not a video).
PREVIEW_HZ = 4.0
PREVIEW_MAX_WIDTH = 320
PREVIEW_JPEG_QUALITY = 70
#: The send queue holds about this much of frames (then frames are dropped), s.
SEND_QUEUE_S = 1.0
MIN_SEND_HWM = 16
#: A scheduled source this far behind its schedule skips to the frame due now
#: (the frames skipped are dropped and counted), s. Generous: a hiccup of the
#: machine is caught up, only a node too slow for its rate drops.
MAX_LAG_S = 1.0
#: How long the ``end`` of a take may wait for room in the send queue, s.
END_TIMEOUT_S = 3.0
#: How long queued messages may take to leave once the node ends, s.
LINGER_S = 2.0
#: A progress line on stderr this often, s.
REPORT_INTERVAL_S = 5.0
#: The I/O thread looks at the stop flag at least this often, s.
_POLL_S = 0.05
_END = b"end"
#: Settings messages kept until the next frame applies them.
_MAX_PENDING = 64


@dataclass(frozen=True)
class CurveKeys:
    """CURVE keys of a node (Z85 bytes, see commands/keys.py): its own key pair
    and the hub's public key (``curve_serverkey``)."""

    public: bytes
    secret: bytes
    server_public: bytes


@dataclass
class NodeStats:
    """What a node did so far.

    Attributes:
        frames_sent: ``pois`` messages handed to ZeroMQ.
        node_dropped: frames not sent: the send queue was full (hub slow or gone)
            or the node fell more than :data:`MAX_LAG_S` behind its schedule.
        missing: frames the source does not have (a take's dropped or damaged
            frame files): skipped, not counted as dropped by the node.
        previews_sent, previews_dropped: ``preview`` messages.
        bytes_sent: bytes of every message sent (all frames of it).
        bytes_per_s: bytes sent per second over the last second or so.
        pongs: pongs received; bad_messages: messages from the hub that broke the
            protocol (dropped); refused_settings: settings the detector refused.
        offset_s, offset_error_s: the hub's clock minus the node's, and its bound.
        start_at: the session's start on the hub's clock (None before a pong).
        last_index: the index of the last frame sent or dropped (-1: none yet).
    """

    frames_sent: int = 0
    node_dropped: int = 0
    missing: int = 0
    previews_sent: int = 0
    previews_dropped: int = 0
    bytes_sent: int = 0
    bytes_per_s: float = 0.0
    hellos_sent: int = 0
    pongs: int = 0
    bad_messages: int = 0
    refused_settings: int = 0
    offset_s: float = 0.0
    offset_error_s: float = math.inf
    start_at: float | None = None
    last_index: int = -1


def make_node_detector(camera: AbstractCamera, settings: Any) -> Any:
    """The detector of ``camera`` from ``settings``, as the studio makes it
    (pipeline/detection/take_settings.py ``detector_for_camera``)."""
    return detector_for_camera(camera, settings)


def check_hub_address(addr: str) -> str:
    """``addr`` if it is a hub to connect to (io/node_protocol.py ``check_address``)."""
    return proto.check_address(addr)


def _json_safe(value: Any) -> Any:
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_json_safe(v) for v in value]
    return str(value)


def _cap_pois(pois: POIs, limit: int = proto.MAX_POIS) -> POIs:
    """At most ``limit`` POIs (the largest; their order kept): a frame with more is
    a lit room, and the hub refuses a message with more."""
    if len(pois) <= limit:
        return pois
    keep = np.sort(np.argsort(-pois.area, kind="stable")[:limit])
    return POIs(xy=pois.xy[keep], area=pois.area[keep], peak=pois.peak[keep])


def preview_jpeg(image: np.ndarray, max_width: int = PREVIEW_MAX_WIDTH) -> tuple[bytes, int, int]:
    """``(JPEG bytes, width, height)`` of ``image`` scaled to at most ``max_width`` px
    wide (quality :data:`PREVIEW_JPEG_QUALITY`)."""
    import cv2

    h, w = image.shape[:2]
    if w > max_width:
        size = (max_width, max(1, round(h * max_width / w)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_JPEG_QUALITY])
    if not ok:  # pragma: no cover - cv2 encodes any uint8 image
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes(), int(image.shape[1]), int(image.shape[0])


class NodeRunner:
    """One camera node (see the module docstring).

    Args:
        camera: the source (not opened yet; :meth:`run` opens and closes it). A
            ReplayCamera or a SyntheticCamera is paced by the hub's ``start_at``;
            any other camera is read as it delivers.
        detector: its POI detector (see :func:`make_node_detector`).
        hub: ``tcp://HOST:PORT`` of the hub's ROUTER.
        keys: CURVE keys, or None for a plain connection (loopback, a trusted LAN).
        source: what the hello says the source is (for the hub's camera list).
        log: where progress lines go (default: stderr); None-returning callable.
        send_hwm: send queue, messages (default: :data:`SEND_QUEUE_S` of frames).
        sndbuf: the kernel's send buffer, bytes (None: the system's).
        max_lag_s, end_timeout_s, linger_s, hello_interval_s, preview_hz, report_interval_s:
            see the module constants.
        clock: the node's clock, s (monotonic).
    """

    def __init__(
        self,
        camera: AbstractCamera,
        detector: Any,
        hub: str,
        *,
        keys: CurveKeys | None = None,
        source: str = "",
        log: Callable[[str], None] | None = None,
        send_hwm: int | None = None,
        sndbuf: int | None = None,
        max_lag_s: float = MAX_LAG_S,
        end_timeout_s: float = END_TIMEOUT_S,
        linger_s: float = LINGER_S,
        hello_interval_s: float = HELLO_INTERVAL_S,
        preview_hz: float = PREVIEW_HZ,
        report_interval_s: float = REPORT_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.camera = camera
        self.detector = detector
        self.hub = check_hub_address(hub)
        self.keys = keys
        self.camera_id = camera.camera_id
        self.source = source or type(camera).__name__
        self._log = log if log is not None else _stderr
        self._send_hwm = send_hwm
        self._sndbuf = sndbuf
        self.max_lag_s = float(max_lag_s)
        self.end_timeout_s = float(end_timeout_s)
        self.linger_s = float(linger_s)
        self.hello_interval_s = float(hello_interval_s)
        self.preview_period_s = 1.0 / preview_hz if preview_hz > 0 else math.inf
        self.report_interval_s = float(report_interval_s)
        self.clock = clock
        self._scheduled = self._is_scheduled(camera)
        self._stats = NodeStats()
        self._lock = threading.Lock()  # the stats, the timing and the pending settings
        self._offset = proto.ClockOffset()
        self._started = threading.Event()  # the first pong came
        self._stop = threading.Event()
        self._session = 0  # +1 per new start_at (a hub that restarted)
        self._hub_start: float | None = None  # start_at of the latest pong
        self._fresh_after = math.inf  # a ping sent after this (node time) is fresh
        self._next_offset = proto.ClockOffset()  # the round trips of a session not used yet
        # After a (re)connection, frames wait for the answer to a ping sent after it
        # (node time): the hub may have restarted, and the frames made meanwhile are
        # on the old session's schedule, which the new hub would misread.
        self._confirm_after: float | None = None
        # Settings messages not applied yet, in order: (detector changes, camera controls).
        self._pending: list[tuple[dict[str, Any], dict[str, Any]]] = []
        self._error: BaseException | None = None
        self._ended = False  # the source ended and `end` was handed to ZeroMQ
        self._thread: threading.Thread | None = None
        self._inproc = f"inproc://node-{id(self):x}"
        self._ctx: zmq.Context | None = None

    # ------------------------------------------------------------ public
    @staticmethod
    def _is_scheduled(camera: AbstractCamera) -> bool:
        from openmocap_studio.cameras.replay import ReplayCamera
        from openmocap_studio.cameras.synthetic import SyntheticCamera

        return isinstance(camera, ReplayCamera | SyntheticCamera)

    @property
    def stats(self) -> NodeStats:
        """A copy of the counters (safe from any thread)."""
        with self._lock:
            return NodeStats(**asdict(self._stats))

    @property
    def connected(self) -> bool:
        """True once the hub answered a ping."""
        return self._started.is_set()

    def stop(self) -> None:
        """Ask :meth:`run` to end (from any thread); no ``end`` is sent."""
        self._stop.set()

    def start(self) -> threading.Thread:
        """Run in a background thread (tests, embedding); :meth:`join` it."""
        self._thread = threading.Thread(target=self._run_catching, name=f"node-{self.camera_id}")
        self._thread.start()
        return self._thread

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the background :meth:`run`; True when it ended. Re-raises its error."""
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                return False
        if self._error is not None:
            raise self._error
        return True

    def _run_catching(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # kept for join()
            self._error = exc

    def run(self) -> int:
        """Open the camera, connect, send until the source ends (a take: then
        ``end``) or :meth:`stop`; returns 0. CameraError when the camera does not
        open; KeyboardInterrupt goes through after cleaning up."""
        self.camera.open()
        ctx = self._ctx = zmq.Context()
        sockets: list[zmq.Socket] = []
        producer: threading.Thread | None = None
        try:
            dealer = self._dealer(ctx)
            sockets.append(dealer)
            pull = ctx.socket(zmq.PULL)
            sockets.append(pull)
            pull.setsockopt(zmq.RCVHWM, self._hwm())
            pull.bind(self._inproc)
            monitor = dealer.get_monitor_socket(
                zmq.EVENT_DISCONNECTED
                | zmq.EVENT_HANDSHAKE_SUCCEEDED
                | zmq.EVENT_HANDSHAKE_FAILED_AUTH
                | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
                | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
            )
            sockets.append(monitor)
            dealer.connect(self.hub)
            w, h = self.camera.resolution
            self._log(
                f"node {self.camera_id}: {w}x{h} at {self.camera.fps:g} fps, "
                f"waiting for the hub at {self.hub}" + (" (CURVE keys)" if self.keys else "")
            )
            producer = threading.Thread(target=self._produce, name=f"node-{self.camera_id}-camera")
            producer.daemon = True  # a live camera stuck in read must not hold the process
            producer.start()
            self._io_loop(dealer, pull, monitor)
        finally:
            self._stop.set()
            if producer is not None:
                producer.join(5.0)
            if sockets:
                with contextlib.suppress(zmq.ZMQError):
                    sockets[0].disable_monitor()
            for s in reversed(sockets):
                # A take that ended lets its last messages leave (LINGER); a node
                # stopped or interrupted drops them and goes.
                s.close(linger=round(self.linger_s * 1000) if self._ended else 0)
            if producer is None or not producer.is_alive():
                ctx.term()
            with contextlib.suppress(Exception):
                self.camera.close()
        if self._error is not None:
            raise self._error
        return 0

    # ------------------------------------------------------------ sockets
    def _hwm(self) -> int:
        if self._send_hwm is not None:
            return max(1, int(self._send_hwm))
        fps = self.camera.fps if self.camera.fps > 0 else 30.0
        # About SEND_QUEUE_S of frames, their previews, a hello and a ping.
        return max(MIN_SEND_HWM, math.ceil(SEND_QUEUE_S * (fps + PREVIEW_HZ)) + 2)

    def _dealer(self, ctx: zmq.Context) -> zmq.Socket:
        s = ctx.socket(zmq.DEALER)
        s.setsockopt(zmq.SNDHWM, self._hwm())
        s.setsockopt(zmq.RCVHWM, 1000)
        # Queue only to a live connection: a frame sent while the hub is gone is
        # dropped now, not delivered stale to the next hub.
        s.setsockopt(zmq.IMMEDIATE, 1)
        s.setsockopt(zmq.RECONNECT_IVL, 100)
        s.setsockopt(zmq.RECONNECT_IVL_MAX, 1000)
        # A hub behind a pulled cable is noticed in 3 s (TCP alone takes minutes).
        s.setsockopt(zmq.HEARTBEAT_IVL, 1000)
        s.setsockopt(zmq.HEARTBEAT_TIMEOUT, 3000)
        s.setsockopt(zmq.MAXMSGSIZE, proto.MAX_MESSAGE_BYTES)
        if self._sndbuf is not None:
            s.setsockopt(zmq.SNDBUF, int(self._sndbuf))
        if self.keys is not None:
            s.curve_publickey = self.keys.public
            s.curve_secretkey = self.keys.secret
            s.curve_serverkey = self.keys.server_public
        return s

    # ------------------------------------------------------------ I/O thread
    def _io_loop(self, dealer: zmq.Socket, pull: zmq.Socket, monitor: zmq.Socket) -> None:
        poller = zmq.Poller()
        for s in (dealer, pull, monitor):
            poller.register(s, zmq.POLLIN)
        now = self.clock()
        next_hello = now
        next_report = now + self.report_interval_s
        rate_t, rate_bytes = now, 0
        told: set[str] = set()
        while not self._stop.is_set():
            if self._error is not None:
                return
            now = self.clock()
            if now >= next_hello:
                self._send_hello(dealer)
                next_hello = now + self.hello_interval_s
                with self._lock:
                    dt = now - rate_t
                    if dt > 0:
                        self._stats.bytes_per_s = (self._stats.bytes_sent - rate_bytes) / dt
                    rate_t, rate_bytes = now, self._stats.bytes_sent
            if now >= next_report:
                next_report = now + self.report_interval_s
                self._report()
            timeout = max(0.0, min(_POLL_S, next_hello - self.clock()))
            events = dict(poller.poll(timeout * 1000.0))
            if dealer in events:
                self._receive(dealer)
            if monitor in events and self._monitor_event(monitor, told):
                with self._lock:
                    self._confirm_after = self.clock()
                self._send_hello(dealer)  # a new connection: be known at once
            if pull in events and self._forward(pull, dealer):
                return  # the source ended and `end` went out

    def _send(self, dealer: zmq.Socket, frames: list[bytes], *, block: bool = False) -> bool:
        try:
            dealer.send_multipart(frames, 0 if block else zmq.NOBLOCK, copy=False)
        except zmq.Again:
            return False
        with self._lock:
            self._stats.bytes_sent += sum(len(f) for f in frames)
        return True

    def _send_hello(self, dealer: zmq.Socket) -> None:
        w, h = self.camera.resolution
        with self._lock:
            st = self._stats
            header = {
                "version": proto.PROTOCOL_VERSION,
                "id": self.camera_id,
                "width": int(w),
                "height": int(h),
                "fps": float(self.camera.fps),
                "frame_count": self.camera.frame_count,
                "source": self.source[:200],
                "node_dropped": st.node_dropped,
                # Beyond the protocol's fields, for the hub's camera list:
                "frames_sent": st.frames_sent,
                "bytes_per_s": round(st.bytes_per_s, 1),
                # The clock offset's error bound (File → Cameras… shows it), ms.
                "clock_error_ms": (
                    round(st.offset_error_s * 1e3, 3) if math.isfinite(st.offset_error_s) else None
                ),
                "detector": self._detector_params(),
            }
        if self._send(dealer, proto.encode("hello", header)):
            with self._lock:
                self._stats.hellos_sent += 1
        self._send(dealer, proto.encode("ping", {"t0": self.clock()}))

    def _detector_params(self) -> dict[str, Any]:
        import dataclasses

        params = self.detector.params
        if not dataclasses.is_dataclass(params):
            return {}
        return {f.name: _json_safe(getattr(params, f.name)) for f in dataclasses.fields(params)}

    def _receive(self, dealer: zmq.Socket) -> None:
        while True:
            try:
                frames = dealer.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return
            t1 = self.clock()
            try:
                message = proto.decode(frames)
                if message.kind == "pong":
                    if self._on_pong(message, t1):
                        self._send(dealer, proto.encode("ping", {"t0": self.clock()}))
                elif message.kind == "settings":
                    self._on_settings(message)
                else:
                    raise proto.ProtocolError(f"a hub does not send {message.kind!r}")
            except proto.ProtocolError as exc:
                with self._lock:
                    self._stats.bad_messages += 1
                    first = self._stats.bad_messages == 1
                if first:
                    self._log(f"node {self.camera_id}: dropped a bad message from the hub: {exc}")

    def _on_pong(self, message: proto.Message, t1: float) -> bool:
        """Keep the round trip; True when a fresh one is needed before frames go.

        A session's schedule is used from the answer to a ping sent after the
        session's first pong came: a hub that held the first pings (until its
        cameras were all there) answers them late, and half such a round trip
        would be the clock's error (seconds), making a late-joining replay skip
        frames. The fresh ping is answered at once.
        """
        h = message.header
        t0, start_at = float(h["t0"]), float(h["start_at"])
        with self._lock:
            st = self._stats
            st.pongs += 1
            if start_at == st.start_at:  # the session in use
                self._offset.add(t0, float(h["t_hub"]), t1)
                begin = pending = False
                if self._confirm_after is not None and t0 >= self._confirm_after:
                    self._confirm_after = None  # the same hub: frames flow again
            else:
                if start_at != self._hub_start:
                    # Another session (a restarted hub, maybe on another clock):
                    # its own round trips, kept apart until it is used.
                    self._hub_start = start_at
                    self._next_offset = proto.ClockOffset()
                    self._fresh_after = t1
                self._next_offset.add(t0, float(h["t_hub"]), t1)
                begin = t0 >= self._fresh_after
                pending = not begin
                if begin:
                    self._offset = self._next_offset
                    self._session += 1
                    st.start_at = start_at
                    self._confirm_after = None
            st.offset_s = self._offset.offset_s
            st.offset_error_s = self._offset.error_s
            again = self._session > 1
        if begin:
            hub_now = t1 + st.offset_s
            self._log(
                f"node {self.camera_id}: {'a new session of ' if again else ''}the hub at "
                f"{self.hub} answers; clock offset {st.offset_s * 1e3:+.3f} ms "
                f"(± {st.offset_error_s * 1e3:.3f} ms), start {start_at - hub_now:+.3f} s from now"
            )
            self._started.set()
        return pending

    def _on_settings(self, message: proto.Message) -> None:
        detector = message.header.get("detector") or {}
        camera = message.header.get("camera") or {}
        if not isinstance(camera, dict):
            raise proto.ProtocolError('"camera" must be an object')
        with self._lock:
            if len(self._pending) >= _MAX_PENDING:  # a hub flooding settings: keep the latest
                del self._pending[0]
            self._pending.append((dict(detector), dict(camera)))

    def _forward(self, pull: zmq.Socket, dealer: zmq.Socket) -> bool:
        """Send what the camera thread made; True once the ``end`` went out."""
        while True:
            try:
                frames = pull.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return False
            session = int.from_bytes(frames[0], "little")
            frames = frames[1:]
            kind = frames[0]
            if kind == _END:
                dealer.setsockopt(zmq.SNDTIMEO, max(0, round(self.end_timeout_s * 1000)))
                self._ended = True
                if not self._send(dealer, frames, block=True):
                    self._log(f"node {self.camera_id}: the hub did not take the end message")
                self._report()
                return True
            with self._lock:
                # A frame of a session that is not (or not yet known to be) the hub's.
                stale = session != self._session or self._confirm_after is not None
            ok = not stale and self._send(dealer, frames)
            with self._lock:
                st = self._stats
                if kind == b"pois":
                    if ok:
                        st.frames_sent += 1
                    else:
                        st.node_dropped += 1
                elif ok:
                    st.previews_sent += 1
                else:
                    st.previews_dropped += 1

    _FAILED = (
        zmq.EVENT_HANDSHAKE_FAILED_AUTH,
        zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL,
        zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL,
    )

    def _monitor_event(self, monitor: zmq.Socket, told: set[str]) -> bool:
        """Log what the connection did (each change once); True when a connection
        just became usable."""
        from zmq.utils.monitor import recv_monitor_message

        usable = False
        while True:
            try:
                event = recv_monitor_message(monitor, zmq.NOBLOCK)["event"]
            except zmq.Again:
                return usable
            if event == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                usable = True
                again = "lost" in told
                told.discard("lost")
                told.discard("refused")
                told.add("up")
                self._log(f"node {self.camera_id}: connected to {self.hub}{' again' * again}")
            elif event == zmq.EVENT_DISCONNECTED and "up" in told:
                told.discard("up")
                told.add("lost")
                self._log(f"node {self.camera_id}: lost the hub; reconnecting by itself")
            elif event in self._FAILED and "refused" not in told:
                told.add("refused")
                hint = "its keys (--keys DIR) do not match" if self.keys else "does it want --keys?"
                self._log(f"node {self.camera_id}: the hub at {self.hub} refused us: {hint}")

    def _report(self) -> None:
        st = self.stats
        self._log(
            f"node {self.camera_id}: {st.frames_sent} frames sent, {st.node_dropped} dropped"
            + (f", {st.missing} missing in the source" if st.missing else "")
            + f", {st.bytes_per_s / 1e3:.1f} kB/s"
        )

    # ------------------------------------------------------------ camera thread
    def _produce(self) -> None:
        assert self._ctx is not None
        push = self._ctx.socket(zmq.PUSH)
        push.setsockopt(zmq.SNDHWM, self._hwm())
        push.connect(self._inproc)
        self._next_preview = -math.inf
        try:
            produce = self._produce_scheduled if self._scheduled else self._produce_live
            last = produce(push)
            if last is not None and not self._stop.is_set():
                push.send_multipart(
                    [self._tag(self._timing()[0]), *proto.encode("end", {"last_index": int(last)})]
                )
        except BaseException as exc:
            if not self._stop.is_set():
                self._error = exc
        finally:
            push.close(linger=round(LINGER_S * 1000))

    def _wait_started(self) -> bool:
        while not self._started.wait(_POLL_S):
            if self._stop.is_set():
                return False
        return not self._stop.is_set()

    def _timing(self) -> tuple[int, float, float]:
        """``(session, start_at, offset_s)`` of the latest pong."""
        with self._lock:
            return self._session, float(self._stats.start_at or 0.0), self._offset.offset_s

    def _produce_scheduled(self, push: zmq.Socket) -> int | None:
        """Frames ``k`` at ``start_at + k / fps``; the last index of the take at its
        end (None for an endless source, or on stop)."""
        if not self._wait_started():
            return None
        fps = float(self.camera.fps)
        count = self.camera.frame_count
        session, k = -1, 0
        while not self._stop.is_set():
            s, start_at, offset = self._timing()
            hub_now = self.clock() + offset
            if s != session:  # the first session, or a hub that restarted
                session = s
                k = max(0, math.ceil((hub_now - start_at) * fps - 1e-9))
            behind = math.floor((hub_now - start_at) * fps) - k
            if behind > self.max_lag_s * fps:
                self._count(node_dropped=behind)
                k += behind
            if count is not None and k >= count:
                return count - 1
            image = self._image_at(k)
            if image is None:
                self._count(missing=1)
                k += 1
                continue
            s, start_at, offset = self._timing()
            if s != session:
                continue
            exposure = start_at + k / fps  # on the hub's clock
            if self._stop.wait(max(0.0, exposure - offset - self.clock())):
                return None
            if self._timing()[0] != session:
                continue
            self._send_frame(push, k, image, exposure, exposure - offset, session)
            k += 1
        return None

    def _image_at(self, k: int) -> np.ndarray | None:
        read_index = getattr(self.camera, "read_index", None)
        if read_index is not None:  # a replayed take: None for a dropped frame
            frame = read_index(k)
            return None if frame is None else frame.image
        return self.camera.render(k)  # type: ignore[attr-defined]

    def _produce_live(self, push: zmq.Socket) -> int | None:
        """Frames as the camera delivers them; the last index when a finite source
        ends (None on stop)."""
        from openmocap_studio.cameras.opencv_camera import CLOCK_EPOCH

        last = -1
        failing = False
        while not self._stop.is_set():
            try:
                frame = self.camera.read()
            except CameraError as exc:
                # Lost (unplugged, a driver hiccup): the hub shows the gap; try again.
                if not failing:
                    self._log(f"node {self.camera_id}: camera lost ({exc}); reopening")
                failing = True
                with contextlib.suppress(Exception):
                    self.camera.close()
                if self._stop.wait(1.0):
                    return None
                with contextlib.suppress(CameraError):
                    self.camera.open()
                continue
            now = self.clock()
            if failing:
                failing = False
                self._log(f"node {self.camera_id}: camera back")
            if frame is None:
                return last
            # The camera's own arrival stamp when it is on the live-camera clock
            # (opencv_camera.camera_clock), else the moment read returned.
            arrival = frame.time_s + CLOCK_EPOCH
            if not abs(arrival - now) < 1.0:
                arrival = now
            if not self._started.is_set():
                continue  # before the hub's first answer: nothing to time it with
            session, _, offset = self._timing()
            last = int(frame.index)
            self._send_frame(push, last, frame.image, arrival + offset, arrival, session)
        return None

    def _apply_settings(self) -> None:
        """The hub's settings messages, each on its own (one refused does not
        refuse the next); in the camera thread, between two frames."""
        with self._lock:
            pending, self._pending = self._pending, []
        for detector, camera in pending:
            if detector:
                self._apply_detector(detector)
            for name, value in camera.items():
                self._apply_control(str(name), value)

    def _apply_detector(self, changes: dict[str, Any]) -> None:
        try:
            self.detector.update_params(**changes)
        except (InputError, TypeError, ValueError) as exc:
            self._count(refused_settings=1)
            self._log(f"node {self.camera_id}: detector settings {changes} refused: {exc}")
            return
        self._log(f"node {self.camera_id}: detector settings {changes}")
        if _sets_auto(changes) and getattr(self.detector.params, "automatic", False):
            # Choose again, from the take's frames where there is a take (as the studio).
            self.detector.retune()
            frames = self.camera.tuning_frames()
            if frames:
                self.detector.tune(frames)

    def _apply_control(self, name: str, value: Any) -> None:
        """A camera control ("exposure", "gain", ...) where the camera has one."""
        set_control = getattr(self.camera, "set_control", None)
        try:
            if set_control is None:
                raise InputError(f"this camera has no control {name!r}")
            got = set_control(name, float(value))
        except (InputError, CameraError, TypeError, ValueError) as exc:
            self._count(refused_settings=1)
            self._log(f"node {self.camera_id}: camera setting {name} refused: {exc}")
            return
        self._log(f"node {self.camera_id}: camera {name} = {got:g}")

    @staticmethod
    def _tag(session: int) -> bytes:
        """The session a frame was made in, ahead of its message on the inproc pipe."""
        return int(session).to_bytes(4, "little")

    def _send_frame(
        self,
        push: zmq.Socket,
        index: int,
        image: np.ndarray,
        time_s: float,
        node_time_s: float,
        session: int,
    ) -> None:
        """Detect and hand the ``pois`` (and maybe a ``preview``) of session
        ``session`` to the I/O thread."""
        if self._pending:
            self._apply_settings()
        pois = _cap_pois(self.detector.detect(image))
        with self._lock:
            dropped = self._stats.node_dropped
            self._stats.last_index = index
        header = {
            "index": index,
            "time_s": time_s,
            "node_time_s": node_time_s,
            "n": len(pois),
            "node_dropped": dropped,
        }
        try:
            push.send_multipart(
                [self._tag(session), *proto.encode("pois", header, proto.pois_payload(pois))],
                zmq.NOBLOCK,
            )
        except zmq.Again:
            self._count(node_dropped=1)
        now = self.clock()
        if now >= self._next_preview:
            self._next_preview = now + self.preview_period_s
            jpeg, w, h = preview_jpeg(image)
            header = {"index": index, "width": w, "height": h}
            with contextlib.suppress(zmq.Again):
                push.send_multipart(
                    [self._tag(session), *proto.encode("preview", header, jpeg)], zmq.NOBLOCK
                )

    def _count(self, **increments: int) -> None:
        with self._lock:
            for name, n in increments.items():
                setattr(self._stats, name, getattr(self._stats, name) + n)


def _sets_auto(changes: dict[str, Any]) -> bool:
    """True when ``changes`` sets some parameter to "auto"."""
    return any(isinstance(v, str) and v.lower() == "auto" for v in changes.values())


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
