"""OSC stream: every frame received on loopback, in order, with the right values."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage

from openmocap_studio.errors import InputError
from openmocap_studio.io.osc_stream import OscStreamWriter, osc_name, parse_address
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.rigid_body import BodyPose

NAMES = ("LKNE", "r should", "Top.Head")


def _receiver() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def _decode(data: bytes) -> tuple[tuple, dict[str, tuple]]:
    bundle = OscBundle(data)
    messages = [m for m in bundle if isinstance(m, OscMessage)]
    assert messages[0].address == "/mocap/frame"
    return tuple(messages[0].params), {m.address: tuple(m.params) for m in messages[1:]}


def test_every_frame_in_order_with_values() -> None:
    rx = _receiver()
    port = rx.getsockname()[1]
    rng = np.random.default_rng(4)
    frames = []
    with OscStreamWriter() as stream:
        stream.open(f"127.0.0.1:{port}", NAMES, 100.0)
        for i in range(300):
            xyz = rng.uniform(-3000, 3000, (3, 3))
            if i % 7 == 0:
                xyz[1] = np.nan  # not reconstructed: not sent
            frames.append(xyz)
            stream.write_frame(Reconstruction(i, i / 100.0, NAMES, xyz, np.zeros(3)))
        received = []
        for _ in range(300):
            received.append(_decode(rx.recv(65536)))
        assert stream.frames_sent == 300
    rx.close()
    for i, ((index, time_s, count), markers) in enumerate(received):
        assert index == i and time_s == pytest.approx(i / 100.0, abs=1e-6)
        expected = {
            f"/mocap/marker/{osc_name(n)}": p
            for n, p in zip(NAMES, frames[i], strict=True)
            if np.all(np.isfinite(p))
        }
        assert count == len(expected) and set(markers) == set(expected)
        for address, point in expected.items():
            # float32 on the wire: 2**-24 relative
            np.testing.assert_allclose(markers[address], point, rtol=2**-23)
    assert "/mocap/marker/r_should" in received[1][1]


def test_address_parsing_and_names() -> None:
    assert parse_address("9001") == ("127.0.0.1", 9001)
    assert parse_address(":9001") == ("127.0.0.1", 9001)
    assert parse_address("10.0.0.5:7000") == ("10.0.0.5", 7000)
    with pytest.raises(InputError, match="HOST:PORT"):
        parse_address("localhost")
    with pytest.raises(InputError, match="outside"):
        parse_address("localhost:70000")
    assert osc_name("boite:gauche ext") == "boite:gauche_ext"
    assert osc_name("a/b#c") == "a_b_c"


def test_no_receiver_does_not_fail() -> None:
    stream = OscStreamWriter()
    stream.open("127.0.0.1:9", NAMES)  # discard port, nobody there
    for i in range(5):
        stream.write_frame(Reconstruction(i, 0.0, NAMES, np.zeros((3, 3)), np.zeros(3)))
    stream.close()
    stream.close()
    with pytest.raises(ValueError, match="not open"):
        stream.write_frame(Reconstruction(0, 0.0, NAMES, np.zeros((3, 3)), np.zeros(3)))


def _rigid(data: bytes) -> tuple[list[str], dict[str, tuple]]:
    """The bundle's message addresses in order, and the /mocap/rigid/* ones' values."""
    messages = [m for m in OscBundle(data) if isinstance(m, OscMessage)]
    rigid = {m.address: tuple(m.params) for m in messages if m.address.startswith("/mocap/rigid/")}
    return [m.address for m in messages], rigid


def test_rigid_bodies_in_the_frames_bundle() -> None:
    rx = _receiver()
    port = rx.getsockname()[1]
    xyz = np.array([[1.0, 2.0, 3.0], [np.nan] * 3, [4.0, 5.0, 6.0]])
    drone = BodyPose(
        "drone 1",
        3,
        0.03,
        np.array([-412.31, 220.05, 1034.77]),
        np.array([0.9239, 0.0, 0.0, 0.3827]),
        4,
        0.21,
    )
    wand = BodyPose("wand", 3, 0.03, np.array([1.0, 2.0, 3.0]), np.array([1.0, 0, 0, 0]), 3, 0.5)
    with OscStreamWriter() as stream:
        stream.open(f"127.0.0.1:{port}", NAMES, 100.0)
        # One body found, one not (None): only the found one is sent.
        stream.write_frame(Reconstruction(3, 0.03, NAMES, xyz, np.zeros(3)), [drone, None])
        stream.write_frame(Reconstruction(4, 0.04, NAMES, xyz, np.zeros(3)), [drone, wand])
        stream.write_frame(Reconstruction(5, 0.05, NAMES, xyz, np.zeros(3)))  # no poses
        first, second, third = (rx.recv(65536) for _ in range(3))
    rx.close()
    addresses, rigid = _rigid(first)
    # The frame, its markers, then the rigid bodies, all in one bundle.
    assert addresses == [
        "/mocap/frame",
        "/mocap/marker/LKNE",
        "/mocap/marker/Top.Head",
        "/mocap/rigid/drone_1",
    ]
    values = rigid["/mocap/rigid/drone_1"]
    assert len(values) == 9 and isinstance(values[7], int) and values[7] == 4
    expected = [-412.31, 220.05, 1034.77, 0.9239, 0.0, 0.0, 0.3827]
    np.testing.assert_allclose(values[:7], expected, rtol=2**-23)  # float32 on the wire
    assert values[8] == pytest.approx(0.21, rel=2**-23)
    assert _decode(first)[0] == (3, pytest.approx(0.03), 2)  # the count is still markers
    assert set(_rigid(second)[1]) == {"/mocap/rigid/drone_1", "/mocap/rigid/wand"}
    assert _rigid(second)[1]["/mocap/rigid/wand"][7:] == (3, 0.5)
    assert _rigid(third)[1] == {}
