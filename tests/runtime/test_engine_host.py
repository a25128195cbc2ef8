"""The engine's publisher (runtime/engine_host.py): what it sends the window, and
how often it looks."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.runtime import engine_host
from openmocap_studio.runtime.shared_frames import FrameReader


def _image(k: int) -> np.ndarray:
    return np.full((48, 64), k, np.uint8) + np.arange(64, dtype=np.uint8)


class _Core:
    """What Publisher reads of a core: one camera with a snapshot."""

    def __init__(self, snap: object) -> None:
        from openmocap_studio.runtime.engine_host import STATUS_PROPERTIES

        for name in STATUS_PROPERTIES:
            setattr(self, name, None)
        self.camera_ids = ["cam0"]
        self.snap = snap

    def camera_resolution(self, cid: str) -> tuple[int, int]:
        return (64, 48)

    def latest_camera(self, cid: str) -> object:
        return self.snap

    def latest_frame_set(self) -> None:
        return None

    def frame_sets_after(self, count: int) -> tuple[int, list]:
        return 0, []


class _Outbox:
    bundles_pending = 0

    def __init__(self) -> None:
        self.sent: list = []

    def send(self, message: object) -> None:
        self.sent.append(message)


def _snapshot(image: np.ndarray) -> object:
    from openmocap_studio.model.pois import POIs
    from openmocap_studio.model.tracked import TrackedPoints
    from openmocap_studio.runtime.snapshots import CameraSnapshot

    return CameraSnapshot("cam0", 3, 0.03, image, POIs(), TrackedPoints(), 100.0, 0, 1.0, "ok")


@pytest.mark.parametrize("shared", [True, False])
def test_the_publisher_shares_images_or_falls_back_to_the_socket(
    shared: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not shared:

        def no_room(*args: object, **kwargs: object) -> None:
            raise OSError("no room")

        monkeypatch.setattr(engine_host, "FrameRing", no_room)
    image = _image(7)
    outbox = _Outbox()
    publisher = engine_host.Publisher(_Core(_snapshot(image)), outbox)  # type: ignore[arg-type]
    reader = FrameReader()
    try:
        publisher.publish()
        bundle = outbox.sent[-1][1]
        snap = bundle.cameras["cam0"]
        if shared:
            assert snap.image.size == 0 and set(bundle.images) == {"cam0"}
            np.testing.assert_array_equal(reader.read(bundle.images["cam0"]), image)
        else:
            assert bundle.images == {}
            np.testing.assert_array_equal(snap.image, image)
    finally:
        reader.close()
        publisher.stop()
    publisher.publish()  # after stop: nothing more is sent
    assert len(outbox.sent) == 1


def test_an_idle_publisher_looks_less_often_until_something_changes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = [100.0]
    monkeypatch.setattr(engine_host.time, "monotonic", lambda: clock[0])
    core = _Core(_snapshot(_image(1)))
    publisher = engine_host.Publisher(core, _Outbox())  # type: ignore[arg-type]
    fast, slow = 1.0 / engine_host.PUBLISH_HZ, 1.0 / engine_host.IDLE_PUBLISH_HZ
    quiet = engine_host.IDLE_AFTER_S + 0.01
    try:
        assert publisher.publish()  # the window's first bundle
        assert publisher.current_period_s() == fast
        clock[0] += quiet
        assert not publisher.publish()  # nothing new to send
        assert publisher.current_period_s() == slow
        publisher.wake()  # a request changed something
        assert publisher.current_period_s() == fast
        clock[0] += quiet
        assert publisher.current_period_s() == slow
        core.snap = _snapshot(_image(2))  # a new frame, with no request
        assert publisher.publish()
        assert publisher.current_period_s() == fast
    finally:
        publisher.stop()
