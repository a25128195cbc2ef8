"""The hub of camera nodes (runtime/hub.py) with fake nodes (zmq DEALER sockets in the
test): the software trigger, frames as camera frames, nodes lost and back, garbage,
CURVE keys. Loopback only."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest
import zmq
import zmq.auth

from openmocap_studio.cameras.base import CameraError
from openmocap_studio.errors import InputError
from openmocap_studio.io.node_protocol import (
    ClockOffset,
    ProtocolError,
    decode,
    encode,
    pois_payload,
)
from openmocap_studio.model.pois import POIs
from openmocap_studio.runtime import hub as hub_module
from openmocap_studio.runtime.hub import NodeHub, parse_address

SIZES = {"cam0": (64, 48), "cam1": (64, 48)}


def free_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


class FakeNode:
    """A DEALER that speaks the node protocol by hand."""

    def __init__(self, ctx, address: str, cam_id: str, keys: Path | None = None) -> None:
        self.sock = ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        if keys is not None:
            pub, sec = zmq.auth.load_certificate(str(keys / "node.key_secret"))
            server, _ = zmq.auth.load_certificate(str(keys / "hub.key"))
            self.sock.curve_publickey, self.sock.curve_secretkey = pub, sec
            self.sock.curve_serverkey = server
        self.sock.connect(address)
        self.cam_id = cam_id

    def send(self, kind: str, header: dict, payload: bytes = b"") -> None:
        self.sock.send_multipart(encode(kind, header, payload))

    def hello(self) -> None:
        self.send("hello", {"version": 1, "id": self.cam_id, "width": 64, "height": 48,
                            "fps": 100.0, "frame_count": None, "source": "test"})  # fmt: skip

    def ping(self, tries: int = 1) -> dict | None:
        """A pong's header, or None when ``tries`` pings (300 ms each) got none."""
        for _ in range(tries):
            self.send("ping", {"t0": time.monotonic()})
            if self.sock.poll(300):
                return decode(self.sock.recv_multipart()).header
        return None

    def frame(self, index: int, xy: list[tuple[float, float]]) -> None:
        pois = POIs(
            np.array(xy, float).reshape(-1, 2), np.full(len(xy), 9.0), np.full(len(xy), 255.0)
        )
        self.send("pois", {"index": index, "time_s": time.monotonic(), "n": len(xy)},
                  pois_payload(pois))  # fmt: skip


@pytest.fixture
def ctx():
    c = zmq.Context()
    yield c
    c.destroy(linger=0)


def wait(predicate, timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_the_trigger_waits_for_every_node_then_frames_arrive_as_camera_frames(ctx) -> None:
    address = free_address()
    hub = NodeHub(address, SIZES, 100.0)
    try:
        a, b = FakeNode(ctx, address, "cam0"), FakeNode(ctx, address, "cam1")
        a.hello()
        assert a.ping() is None  # no pong before every camera's node is here
        b.hello()
        pong = a.ping(tries=10)
        assert pong is not None and pong["start_at"] > pong["t_hub"] - 1e-3
        cam = hub.cameras["cam0"]
        cam.open()
        a.frame(0, [(10.5, 20.25), (30.0, 40.0)])
        frame = cam.read()
        assert frame.index == 0 and frame.image.shape == (48, 64)
        np.testing.assert_allclose(frame.pois.xy, [[10.5, 20.25], [30.0, 40.0]])
        a.send("end", {"last_index": 0})
        assert cam.read() is None  # a replayed take's last frame: the camera ended
        stats = hub.stats()["cam0"]
        assert stats.connected and stats.frames == 1 and stats.source == "test"
    finally:
        hub.close()


def test_a_silent_node_is_a_lost_camera_until_it_is_back(ctx, monkeypatch) -> None:
    monkeypatch.setattr(hub_module, "NODE_TIMEOUT_S", 0.3)
    address = free_address()
    hub = NodeHub(address, {"cam0": (64, 48)}, 100.0)
    try:
        cam = hub.cameras["cam0"]
        with pytest.raises(CameraError, match="no node"):
            cam.open()
        node = FakeNode(ctx, address, "cam0")
        node.hello()
        wait(lambda: hub.stats()["cam0"].connected)
        cam.open()
        with pytest.raises(CameraError, match="silent"):
            cam.read()  # nothing for NODE_TIMEOUT_S
        again = FakeNode(ctx, address, "cam0")  # a restarted node: a new socket
        again.hello()
        again.ping()
        again.frame(7, [(1.0, 2.0)])
        wait(lambda: hub.stats()["cam0"].frames == 1)
        cam.open()
        assert cam.read().index == 7
    finally:
        hub.close()


def test_garbage_oversized_and_unknown_messages_are_dropped_and_counted(ctx) -> None:
    address = free_address()
    hub = NodeHub(address, SIZES, 100.0)
    try:
        raw = ctx.socket(zmq.DEALER)
        raw.setsockopt(zmq.LINGER, 0)
        raw.connect(address)
        rng = np.random.default_rng(0)
        bad = [
            [b"pois"],
            [b"nope", b"{}"],
            [b"pois", b"not json"],
            [b"pois", b'{"index": 1, "time_s": 0, "n": 3}', b"short"],
            [b"hello", b'{"version": 9}'],
            [b"pois", b'{"index": -1, "time_s": 0, "n": 0}'],
            [b"ping", b'{"t0": "x"}'],
            [b"pois", b"[1,2]"],
            [b"\xff\xfe", b"{}"],
        ]
        for i in range(1000):
            if i % 10 == 9:
                raw.send_multipart([b"preview", b'{"index": 0}', rng.bytes(64)])  # not an image
            else:
                raw.send_multipart(bad[i % len(bad)])
        node = FakeNode(ctx, address, "cam9")  # an id the calibration does not have
        node.hello()
        wait(lambda: hub.rejected + hub.unknown >= 1000)
        assert hub.rejected >= 900 and hub.unknown >= 1
        # Oversized: the socket refuses it (ZMQ_MAXMSGSIZE) and the hub goes on.
        big = ctx.socket(zmq.DEALER)
        big.setsockopt(zmq.LINGER, 0)
        big.connect(address)
        big.send_multipart(
            [b"preview", b'{"index": 0}', b"x" * (hub_module.MAX_MESSAGE_BYTES + 10)]
        )
        good, other = FakeNode(ctx, address, "cam0"), FakeNode(ctx, address, "cam1")
        good.hello()
        other.hello()  # (kept referenced: a collected socket may never send)
        assert good.ping(tries=10) is not None  # still answering
    finally:
        hub.close()


def test_with_keys_a_client_without_them_is_refused(ctx, tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    (keys / "authorized").mkdir(parents=True)
    zmq.auth.create_certificates(str(keys), "hub")
    zmq.auth.create_certificates(str(keys), "node")
    (keys / "authorized" / "node.key").write_bytes((keys / "node.key").read_bytes())
    address = free_address()
    hub = NodeHub(address, {"cam0": (64, 48)}, 100.0, keys_dir=keys)
    try:
        stranger = FakeNode(ctx, address, "cam0")
        stranger.hello()
        assert stranger.ping() is None
        assert not hub.stats()["cam0"].connected  # nothing of it got in
        friend = FakeNode(ctx, address, "cam0", keys=keys)
        friend.hello()
        assert friend.ping(tries=10) is not None
        assert hub.stats()["cam0"].connected
    finally:
        hub.close()
    with pytest.raises(InputError, match="keys"):
        NodeHub(free_address(), {"cam0": (64, 48)}, 100.0, keys_dir=tmp_path / "none")


def test_addresses_and_messages_are_checked() -> None:
    assert parse_address("tcp://127.0.0.1:5600") == "tcp://127.0.0.1:5600"
    for bad in ("127.0.0.1:5600", "tcp://host", "udp://1.2.3.4:5", "tcp://h:70000"):
        with pytest.raises(InputError, match="--hub"):
            parse_address(bad)
    frames = encode(
        "pois", {"index": 3, "time_s": 1.5, "n": 1}, pois_payload(POIs([[1, 2]], [3], [4]))
    )
    assert decode(frames).header["index"] == 3
    with pytest.raises(ProtocolError):
        decode([b"pois", b'{"index": 3, "time_s": 1.5, "n": 1}', b"\x00" * 15])
    clock = ClockOffset()
    assert not clock.known and clock.offset_s == 0.0
    clock.add(10.0, 110.02, 10.05)  # a long round trip ...
    clock.add(20.0, 120.004, 20.01)  # ... and a short one: it wins
    assert clock.offset_s == pytest.approx(99.999) and clock.error_s == pytest.approx(0.005)


def test_the_studio_uses_nodes_as_cameras_and_sends_them_detector_changes(ctx, tmp_path) -> None:
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import PendulumScene
    from openmocap_studio.runtime.core import MocapCore

    rig = SyntheticRig.around(PendulumScene(1), 2, width=64, height=48, seed=0)
    address = free_address()
    core = MocapCore.instance()
    try:
        core.use_hub(address, rig.calibration)
        assert core.is_hub and core.camera_ids == ["cam0", "cam1"]
        nodes = [FakeNode(ctx, address, c) for c in ("cam0", "cam1")]
        for node in nodes:
            node.hello()
        wait(lambda: all(s.connected for s in core.node_stats().values()))
        core.update_params("detector", threshold=150)
        for node in nodes:
            assert node.sock.poll(2000)
            message = decode(node.sock.recv_multipart())
            assert message.kind == "settings" and message.header["detector"]["threshold"] == 150
    finally:
        MocapCore.reset_instance()
