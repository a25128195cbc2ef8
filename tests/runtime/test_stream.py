"""The studio streams every frame set over OSC while it runs (issue 6 §5)."""

from __future__ import annotations

import socket
import threading

import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.runtime.core import MocapCore


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_stream_while_live(qtbot) -> None:
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    frames: list[int] = []
    markers: list[str] = []
    dispatcher = Dispatcher()
    dispatcher.map("/mocap/frame", lambda _a, index, *_rest: frames.append(int(index)))
    dispatcher.map("/mocap/marker/*", lambda address, *_xyz: markers.append(address))
    port = free_udp_port()
    server = ThreadingOSCUDPServer(("127.0.0.1", port), dispatcher)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    core = MocapCore.instance()
    try:
        core.use_synthetic_rig(3, "pendulum", 100.0, realtime=False)
        core.start_stream(f"127.0.0.1:{port}")
        assert core.stream_target == f"127.0.0.1:{port}"
        core.start()
        qtbot.waitUntil(lambda: len(frames) >= 20, timeout=20000)
        core.stop_stream()
        got = list(frames)
        assert got == sorted(got) and len(set(got)) == len(got)  # in order, once each
        assert markers and all(a.startswith("/mocap/marker/") for a in markers)
        assert core.stream_target is None
    finally:
        MocapCore.reset_instance()
        server.shutdown()
        server.server_close()
        thread.join(5)


def test_bad_stream_address() -> None:
    core = MocapCore.instance()
    try:
        core.use_synthetic_rig(2, "pendulum", 100.0, realtime=False)
        with pytest.raises(InputError):
            core.start_stream("nohost:notaport")
    finally:
        MocapCore.reset_instance()
