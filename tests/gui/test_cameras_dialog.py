"""File → Cameras…: list, open several (a video file and a fake PS3 Eye), live settings."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from tests.cameras.ps3eye.fake_usb import FakeBackend, FakePS3Eye

import openmocap_studio.cameras.discovery as discovery
import openmocap_studio.gui.cameras_dialog as module
from openmocap_studio.cameras.discovery import CameraInfo, open_camera
from openmocap_studio.cameras.ps3eye import registers as R
from openmocap_studio.gui.cameras_dialog import CamerasDialog
from openmocap_studio.runtime.core import MocapCore

pytestmark = pytest.mark.gui


def _clip(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (160, 120), False)
    for i in range(5):
        writer.write(np.full((120, 160), 10 * i, np.uint8))
    writer.release()
    return path


def test_cameras_dialog_opens_cameras_and_sets_controls(qtbot, tmp_path, monkeypatch) -> None:
    MocapCore.reset_instance()
    core = MocapCore.instance()
    eye = FakePS3Eye()
    backend = FakeBackend(eye)
    clip = _clip(tmp_path / "clip.mkv")
    found = [
        CameraInfo("opencv", 0, "clip", str(clip)),
        CameraInfo("ps3eye", 0, "PS3 Eye #0 (USB bus 1, address 5)"),
    ]

    def fake_open(info, **settings):
        if info.kind == "ps3eye":
            settings.update(backend=backend, sleep=lambda s: None)
        return open_camera(info, **settings)

    # The core opens the cameras (where the capture runs).
    monkeypatch.setattr(discovery, "open_camera", fake_open)
    dialog = CamerasDialog(core=core, discover=lambda: found)
    qtbot.addWidget(dialog)
    try:
        assert dialog.list.count() == 2 and "PS3 Eye #0" in dialog.list.item(1).text()
        assert not dialog.open_checked() and "check" in dialog.last_error
        dialog.resolution.setCurrentText("320x240")
        dialog.fps.setValue(150.0)
        dialog.check(0)
        dialog.check(1)
        assert dialog.open_checked(), dialog.last_error
        assert core.camera_ids == ["cam0", "cam1"]
        assert core.camera_resolution("cam0") == (160, 120)  # the file's own size
        assert core.camera_resolution("cam1") == (320, 240)
        rows = {dialog.table.item(r, 0).text(): r for r in range(dialog.table.rowCount())}
        assert dialog.table.item(rows["cam1"], 3).text() == "150"  # the rate the eye runs at
        assert dialog.table.item(rows["cam0"], 2).text() == "160x120"
        assert dialog.set_control("cam1", "gain", 20) == 20.0
        assert eye.sensor[R.SENSOR_GAIN] == 0x34
        # An edit in the table goes to the camera too.
        dialog.table.item(rows["cam1"], 4).setText("50")
        assert eye.sensor[R.SENSOR_EXPOSURE_LOW] == 100
    finally:
        dialog.close()
        for camera_id in dialog.opened:
            core.camera(camera_id).close()
        MocapCore.reset_instance()


def test_no_camera_found_says_so(qtbot) -> None:
    dialog = CamerasDialog(core=MocapCore.instance(), discover=lambda: [])
    qtbot.addWidget(dialog)
    assert "No camera found" in dialog.message.text()
    dialog.close()
    MocapCore.reset_instance()


def test_a_hub_lists_its_camera_nodes(qtbot) -> None:
    import socket

    import zmq

    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import PendulumScene
    from openmocap_studio.io.node_protocol import encode

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    rig = SyntheticRig.around(PendulumScene(1), 2, width=64, height=48, seed=0)
    core = MocapCore.instance()
    ctx = zmq.Context()
    try:
        core.use_hub(address, rig.calibration)
        node = ctx.socket(zmq.DEALER)
        node.setsockopt(zmq.LINGER, 0)
        node.connect(address)
        node.send_multipart(encode("hello", {"version": 1, "id": "cam1", "width": 64,
                                             "height": 48, "fps": 100.0, "frame_count": None,
                                             "source": "pi-3 ps3eye:0"}))  # fmt: skip
        qtbot.waitUntil(lambda: core.node_stats()["cam1"].connected, timeout=5000)
        dialog = CamerasDialog(core=core, discover=lambda: [])
        qtbot.addWidget(dialog)
        rows = {
            dialog.table.item(r, 0).text(): [
                dialog.table.item(r, c).text() for c in range(dialog.table.columnCount())
            ]
            for r in range(dialog.table.rowCount())
        }
        assert sorted(rows) == ["cam0", "cam1"]
        status = module.SETTINGS_COLUMNS.index("Status")
        source = module.SETTINGS_COLUMNS.index("Source")
        assert "node connected" in rows["cam1"][status]
        assert "node not connected" in rows["cam0"][status]
        assert rows["cam1"][source] == "node: pi-3 ps3eye:0"
        dialog.close()
    finally:
        MocapCore.reset_instance()
        ctx.destroy(linger=0)
