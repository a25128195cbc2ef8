"""Camera nodes (runtime/node.py) against a tiny fake hub on loopback.

The fake hub is a ZeroMQ ROUTER bound to 127.0.0.1 that records what arrives and
answers each ping with a pong whose ``start_at`` is the first ping's time + 0.2 s
(on a clock shifted by ``clock_shift`` s, so that the node must map its clock).
No test asserts how long something took: waits are bounded only to fail
instead of hanging.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

from openmocap_studio.cameras.base import AbstractCamera
from openmocap_studio.cameras.replay import ReplayCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.commands.keys import HUB_SECRET, load_node_keys, write_keys
from openmocap_studio.io import node_protocol as proto
from openmocap_studio.model.frame import Frame
from openmocap_studio.pipeline.runner import PipelineSettings
from openmocap_studio.runtime.node import (
    CurveKeys,
    NodeRunner,
    check_hub_address,
    make_node_detector,
)

FRAMES = 20
TIMEOUT_S = 30.0
#: A fake hub's messages are read once none came for this long, s.
SETTLE_S = 0.2


def wait_for(predicate: Callable[[], object], what: str, timeout: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


class FakeHub:
    """A ROUTER on loopback: records ``(identity, Message, hub time)``, answers pings.

    ``hang_on``: stop reading altogether after the first message of this kind (a
    hub that hangs). ``hold_s``: the pings of the first ``hold_s`` s are answered only then,
    all at once (a hub waiting for its other cameras). ``keys_dir``: a CURVE
    server with the keys of ``openmocap-studio keys``, accepting the clients in
    ``keys_dir/authorized``.
    """

    def __init__(
        self,
        port: int | None = None,
        *,
        start_in: float = 0.2,
        clock_shift: float = 0.0,
        hang_on: str | None = None,
        keys_dir: Path | None = None,
        rcvhwm: int = 1000,
        rcvbuf: int | None = None,
        hold_s: float = 0.0,
    ) -> None:
        self.clock_shift = clock_shift
        self.hold_s = hold_s
        self._held: list[tuple[bytes, float]] = []  # pings not answered yet
        self._release: float | None = None
        self.ctx = zmq.Context()
        self.auth: ThreadAuthenticator | None = None
        self.sock = self.ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.RCVHWM, rcvhwm)
        if rcvbuf is not None:
            self.sock.setsockopt(zmq.RCVBUF, rcvbuf)
        if keys_dir is not None:
            self.auth = ThreadAuthenticator(self.ctx)
            self.auth.start()
            self.auth.configure_curve(domain="*", location=str(keys_dir / "authorized"))
            public, secret = zmq.auth.load_certificate(str(keys_dir / HUB_SECRET))
            self.sock.curve_publickey, self.sock.curve_secretkey = public, secret
            self.sock.curve_server = True
        if port is None:
            self.port = self.sock.bind_to_random_port("tcp://127.0.0.1")
        else:
            self.port = port
            deadline = time.monotonic() + TIMEOUT_S
            while True:  # the previous hub's port may take a moment to be free
                try:
                    self.sock.bind(f"tcp://127.0.0.1:{port}")
                    break
                except zmq.ZMQError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.05)
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.start_in = start_in
        self.start_at: float | None = None  # set by the first ping: its time + start_in
        self.hang_on = hang_on
        self.hung = False
        self.received: list[tuple[bytes, proto.Message, float]] = []
        self._lock = threading.Lock()
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="fake-hub")
        self._thread.start()

    def now(self) -> float:
        return time.monotonic() + self.clock_shift

    def _loop(self) -> None:
        while not self._stop.is_set():
            if self.hung:
                self._stop.wait(0.01)  # hung: reads nothing more
                continue
            while not self._outbox.empty():
                identity, kind, header = self._outbox.get()
                self.sock.send_multipart([identity, *proto.encode(kind, header)])
            if self._held and self.now() >= self._release:
                held, self._held = self._held, []
                for identity, t0 in held:
                    self._pong(identity, t0)
            if not self.sock.poll(10):
                continue
            identity, *frames = self.sock.recv_multipart()
            message = proto.decode(frames)
            with self._lock:
                self.received.append((identity, message, self.now()))
            self.hung = self.hung or message.kind == self.hang_on
            if message.kind == "ping":
                if self._release is None:
                    self._release = self.now() + self.hold_s
                if self.now() < self._release:
                    self._held.append((identity, message.header["t0"]))
                else:
                    self._pong(identity, message.header["t0"])

    def _pong(self, identity: bytes, t0: float) -> None:
        if self.start_at is None:
            self.start_at = self.now() + self.start_in
        pong = {"t0": t0, "t_hub": self.now(), "start_at": self.start_at}
        self.sock.send_multipart([identity, *proto.encode("pong", pong)])

    def send(self, identity: bytes, kind: str, header: dict) -> None:
        self._outbox.put((identity, kind, header))

    def messages(self, kind: str | None = None, camera_id: str | None = None) -> list:
        """``(identity, Message, hub time)`` received, of one kind and/or one node
        (its identity is the one its hellos came with). Waits until nothing new has
        come for a moment: a node that has returned has sent everything, but this
        hub's receiving thread may still be reading it."""
        settled_at, count = time.monotonic(), -1
        give_up = settled_at + 5 * SETTLE_S  # a node still running never settles
        while time.monotonic() - settled_at < SETTLE_S and time.monotonic() < give_up:
            with self._lock:
                now_count = len(self.received)
            if now_count != count:
                settled_at, count = time.monotonic(), now_count
            time.sleep(0.01)
        with self._lock:
            got = list(self.received)
        if camera_id is not None:
            ids = {i for i, m, _ in got if m.kind == "hello" and m.header["id"] == camera_id}
            got = [r for r in got if r[0] in ids]
        return [r for r in got if kind is None or r[1].kind == kind]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close(linger=0)
        if self.auth is not None:
            self.auth.stop()
        self.ctx.term()


@pytest.fixture(scope="module")
def take(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 cameras, 20 frames of a pendulum at 100 Hz, 320x240."""
    scene = PendulumScene(3)
    rig = SyntheticRig.around(scene, 3, width=320, height=240, seed=2)
    out = tmp_path_factory.mktemp("node") / "pendulum"
    render_take(scene, rig, out, frames=FRAMES, seed=2, workers=2)
    return out


@pytest.fixture
def hubs():
    """Fake hubs made by a test (``hubs(**options)``), all closed after it."""
    made: list[FakeHub] = []

    def make(**options) -> FakeHub:
        made.append(FakeHub(**options))
        return made[-1]

    yield make
    for hub in made:
        hub.close()


@pytest.fixture
def nodes():
    """NodeRunners started by a test (``nodes(camera, hub, **options)``), all
    stopped and joined after it. Progress lines go to ``runner.lines``."""
    made: list[NodeRunner] = []

    def make(camera: AbstractCamera, hub: FakeHub, detector=None, **options) -> NodeRunner:
        lines: list[str] = []
        detector = detector or make_node_detector(camera, PipelineSettings())
        runner = NodeRunner(camera, detector, hub.address, log=lines.append, **options)
        runner.lines = lines  # type: ignore[attr-defined]
        made.append(runner)
        runner.start()
        return runner

    yield make
    for runner in made:
        runner.stop()
    for runner in made:
        assert runner.join(TIMEOUT_S), f"node {runner.camera_id} did not stop"


def synthetic_camera(camera_id: str = "cam0", fps: float = 50.0):
    rig = SyntheticRig.around(PendulumScene(2), 2, width=160, height=120, seed=1)
    return {c.camera_id: c for c in rig.cameras(fps=fps, loop=True)}[camera_id]


# ---------------------------------------------------------------- replay
def test_a_replayed_camera_sends_every_frame_on_the_hubs_schedule_then_end(take, hubs, nodes):
    hub = hubs(clock_shift=1000.0)
    runner = nodes(ReplayCamera(take, "cam1"), hub)
    assert runner.join(TIMEOUT_S)  # it ends by itself after the take
    got = hub.messages(camera_id="cam1")
    kinds = [m.kind for _, m, _ in got]
    assert kinds[0] == "hello" and kinds[-1] == "end"
    assert got[-1][1].header == {"last_index": FRAMES - 1}
    pois = [(m, t) for _, m, t in got if m.kind == "pois"]
    assert [m.header["index"] for m, _ in pois] == list(range(FRAMES))

    reference_camera = ReplayCamera(take, "cam1")
    reference = make_node_detector(reference_camera, PipelineSettings())
    fps = reference_camera.fps
    for message, arrived in pois:
        k = message.header["index"]
        expected = reference.detect(reference_camera.read_index(k).image)
        sent = proto.pois_from(message)
        # The detector's POIs at the wire's precision (whatever the protocol carries).
        wire = proto.pois_from(proto.Message("pois", {}, proto.pois_payload(expected)))
        assert len(sent) == len(expected) == message.header["n"] > 0
        assert np.array_equal(sent.xy, wire.xy)
        assert np.array_equal(sent.area, wire.area)
        assert np.array_equal(sent.peak, wire.peak)
        assert np.allclose(sent.xy, expected.xy, atol=1e-4, rtol=0)
        # The software trigger: frame k is exposed at start_at + k / fps (hub clock),
        assert message.header["time_s"] == pytest.approx(hub.start_at + k / fps, abs=1e-6)
        # never sent before its exposure, and timed on the node's clock too.
        assert arrived >= message.header["time_s"] - 0.02
        assert message.header["node_time_s"] + 1000.0 == pytest.approx(
            message.header["time_s"], abs=0.05
        )
        assert message.header["node_dropped"] == 0
    hello = got[0][1].header
    assert (hello["width"], hello["height"], hello["fps"]) == (320, 240, fps)
    assert hello["frame_count"] == FRAMES and hello["version"] == proto.PROTOCOL_VERSION
    previews = [m for _, m, _ in got if m.kind == "preview"]
    assert previews
    image = cv2.imdecode(np.frombuffer(previews[0].payload, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape == (previews[0].header["height"], previews[0].header["width"])
    st = runner.stats
    assert (st.frames_sent, st.node_dropped, st.missing) == (FRAMES, 0, 0)
    assert st.bytes_sent > 0 and st.offset_s == pytest.approx(1000.0, abs=0.05)


def test_missing_and_damaged_frames_of_a_take_are_skipped(take, tmp_path, hubs, nodes):
    import shutil

    copy = tmp_path / "take"
    shutil.copytree(take, copy)
    frames = sorted((copy / "cam0").glob("*.png"))
    frames[3].unlink()
    frames[7].write_bytes(frames[7].read_bytes()[:40])  # truncated: cannot be decoded
    hub = hubs()
    camera = ReplayCamera(copy, "cam0", on_damaged=lambda error: None)
    detector = make_node_detector(ReplayCamera(take, "cam0"), PipelineSettings())
    runner = nodes(camera, hub, detector=detector)
    assert runner.join(TIMEOUT_S)
    indices = [m.header["index"] for _, m, _ in hub.messages("pois")]
    assert indices == [k for k in range(FRAMES) if k not in (3, 7)]
    assert hub.messages("end")[0][1].header["last_index"] == FRAMES - 1
    assert (runner.stats.missing, runner.stats.node_dropped) == (2, 0)


def test_a_node_that_starts_late_begins_at_the_frame_due_now(take, hubs, nodes):
    hub = hubs(start_in=-0.1)  # the session started 0.1 s ago: frame 10 is due
    runner = nodes(ReplayCamera(take, "cam2"), hub)
    assert runner.join(TIMEOUT_S)
    indices = [m.header["index"] for _, m, _ in hub.messages("pois")]
    assert indices and indices[0] >= 10
    assert indices == list(range(indices[0], FRAMES))
    assert hub.messages("end")

    late = hubs(start_in=-60.0)  # the take is long over: nothing to send, only the end
    runner = nodes(ReplayCamera(take, "cam2"), late)
    assert runner.join(TIMEOUT_S)
    assert not late.messages("pois") and late.messages("end")


def test_a_hub_that_answers_its_first_pings_late_does_not_skew_the_start(take, hubs, nodes):
    # Half of a 1 s round trip would put the node's idea of the hub's clock 0.5 s
    # ahead: past this 0.2 s take. It waits for a fresh round trip instead.
    hub = hubs(hold_s=1.0)
    runner = nodes(ReplayCamera(take, "cam0"), hub)
    assert runner.join(TIMEOUT_S)
    assert [m.header["index"] for _, m, _ in hub.messages("pois")] == list(range(FRAMES))
    assert runner.stats.offset_s == pytest.approx(0.0, abs=0.05)
    assert runner.stats.offset_error_s < 0.05


# ---------------------------------------------------------------- flow control
class BurstCamera(AbstractCamera):
    """A live camera far faster than any hub: the same frame of ~770 blobs, at once."""

    camera_id = "burst"

    def __init__(self) -> None:
        image = np.full((240, 320), 10, np.uint8)
        image[2::10, 2::10] = 250
        image[3::10, 2::10] = 250
        image[2::10, 3::10] = 250
        self.image = image
        self.reads = 0

    def open(self) -> None: ...

    def close(self) -> None: ...

    @property
    def resolution(self) -> tuple[int, int]:
        return 320, 240

    @property
    def fps(self) -> float:
        return 100.0

    def read(self) -> Frame:
        self.reads += 1
        return Frame(self.image, self.reads - 1, time.monotonic(), self.camera_id)


def test_a_hub_that_stops_reading_never_blocks_the_camera_frames_are_dropped(hubs, nodes):
    hub = hubs(hang_on="pois", rcvhwm=4, rcvbuf=4096)
    camera = BurstCamera()
    settings = PipelineSettings(detector_params={"threshold": 200, "min_area": 2, "max_area": 50})
    runner = nodes(camera, hub, detector=settings.make_detector("burst"), send_hwm=8, sndbuf=4096)
    wait_for(lambda: runner.stats.node_dropped >= 200, "dropped frames")
    reads = camera.reads
    wait_for(lambda: camera.reads > reads + 200, "the camera still read")  # not blocked
    st = runner.stats
    assert len(hub.messages("pois")) <= st.frames_sent < camera.reads
    assert st.frames_sent + st.node_dropped <= camera.reads
    runner.stop()
    assert runner.join(TIMEOUT_S)


# ---------------------------------------------------------------- reconnects
def test_a_restarted_hub_learns_the_node_again(hubs, nodes):
    first = hubs()
    runner = nodes(synthetic_camera(), first)
    wait_for(lambda: first.messages("pois"), "frames at the first hub")
    port = first.port
    first.close()
    second = hubs(port=port, start_in=0.5, clock_shift=50.0)
    wait_for(lambda: second.messages("hello"), "a hello at the restarted hub")
    wait_for(lambda: len(second.messages("pois")) >= 3, "frames at the restarted hub")
    assert second.messages("hello")[0][1].header["id"] == "cam0"
    # The new session's schedule (its start_at, its clock), not the old one's.
    for _, m, _ in second.messages("pois"):
        k = m.header["index"]
        assert m.header["time_s"] == pytest.approx(second.start_at + k / 50.0, abs=1e-6)
    assert runner.stats.offset_s == pytest.approx(50.0, abs=0.05)
    assert any("new session" in line for line in runner.lines)  # type: ignore[attr-defined]


# ---------------------------------------------------------------- settings
def test_settings_from_the_hub_change_the_detector(hubs, nodes):
    hub = hubs()
    runner = nodes(synthetic_camera(), hub)
    wait_for(lambda: hub.messages("pois"), "frames")
    identity = hub.messages("hello")[0][0]
    hub.send(identity, "settings", {"detector": {"threshold": 77, "min_area": 3}})
    wait_for(lambda: runner.detector.params.threshold == 77, "the new threshold")
    assert runner.detector.params.min_area == 3
    wait_for(
        lambda: hub.messages("hello")[-1][1].header["detector"]["threshold"] == 77,
        "a hello telling the new threshold",
    )
    assert hub.messages("hello")[-1][1].header["clock_error_ms"] >= 0
    hub.send(identity, "settings", {"detector": {"threshold": 999}})
    hub.send(identity, "settings", {"detector": {"no_such_field": 1}})
    wait_for(lambda: runner.stats.refused_settings == 2, "bad settings refused")
    assert runner.detector.params.threshold == 77
    n = len(hub.messages("pois"))
    wait_for(lambda: len(hub.messages("pois")) > n + 3, "frames after bad settings")


# ---------------------------------------------------------------- keys
def test_only_a_node_with_the_keys_reaches_a_curve_hub(take, tmp_path, hubs, nodes):
    keys_dir = tmp_path / "keys"
    write_keys(keys_dir)
    stranger_dir = tmp_path / "stranger"
    write_keys(stranger_dir)
    hub = hubs(keys_dir=keys_dir)
    keys = load_node_keys(keys_dir)
    stranger_keys = load_node_keys(stranger_dir)
    # Its own key pair, not admitted, but the right hub's public key.
    stranger = CurveKeys(stranger_keys.public, stranger_keys.secret, keys.server_public)
    plain = nodes(ReplayCamera(take, "cam1"), hub)
    foreign = nodes(ReplayCamera(take, "cam2"), hub, keys=stranger)
    keyed = nodes(ReplayCamera(take, "cam0"), hub, keys=keys)
    assert keyed.join(TIMEOUT_S)
    got = hub.messages(camera_id="cam0")
    assert [m.header["index"] for _, m, _ in got if m.kind == "pois"] == list(range(FRAMES))
    assert got[-1][1].kind == "end"
    wait_for(lambda: any("refused" in line for line in plain.lines), "plain node told")  # type: ignore[attr-defined]
    wait_for(lambda: any("refused" in line for line in foreign.lines), "stranger told")  # type: ignore[attr-defined]
    # Every message the hub got came from the keyed node; the others never got a pong.
    assert {identity for identity, _, _ in hub.received} == {got[0][0]}
    assert not plain.connected and not foreign.connected


def test_hub_addresses_must_be_tcp_host_port():
    assert check_hub_address("tcp://127.0.0.1:5600") == "tcp://127.0.0.1:5600"
    assert check_hub_address("tcp://[::1]:5600") == "tcp://[::1]:5600"
    assert check_hub_address("tcp://mocap-hub.local:1") == "tcp://mocap-hub.local:1"
    from openmocap_studio.errors import InputError

    for bad in ("127.0.0.1:5600", "tcp://host", "tcp://host:0", "tcp://host:70000",
                "tcp://*:5600", "udp://host:5600", "tcp://::1:5600", "tcp://:5600"):  # fmt: skip
        with pytest.raises(InputError, match="--hub"):
            check_hub_address(bad)
