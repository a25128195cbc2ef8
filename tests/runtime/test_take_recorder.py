"""Raw take recording: a recorded synthetic take processed offline gives the live TRC."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cli import main
from openmocap_studio.errors import InputError
from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.pois import POIs
from openmocap_studio.runtime.core import MocapCore
from openmocap_studio.runtime.take_recorder import TakeRecorder, read_pois

FRAMES = 40


@pytest.mark.parametrize("image_format", ["png", "pgm"])
def test_recorded_take_processes_to_the_live_trc(
    core: MocapCore, tmp_path: Path, wait_until, image_format: str, capsys
) -> None:
    core.use_synthetic_rig(3, "walking", 100.0, realtime=False, width=320, height=240)
    live = tmp_path / "live" / "capture.trc"
    live.parent.mkdir()
    take_dir = tmp_path / "take"
    core.start_recording(live, ["trc"], max_frames=FRAMES)
    core.start_take_recording(take_dir, image_format=image_format, max_frames=FRAMES)
    core.start()
    wait_until(lambda: core.recording_path is None and not core.is_recording_take, 60)
    rig_cams = {c: core.camera(c) for c in core.camera_ids}
    core.stop()
    stats = core.take_recorder.stats()
    assert stats.frames == dict.fromkeys(rig_cams, FRAMES)
    assert stats.total_dropped == 0 and stats.errors == 0
    assert stats.frame_count == FRAMES

    take = read_take(take_dir)
    assert take.complete and take.frame_count == FRAMES and take.ids == list(rig_cams)
    for cid, cam in rig_cams.items():
        assert take.frame_path(cid, 0).suffix == f".{image_format}"
        assert np.array_equal(read_frame(take, cid, 7), cam.render(7))  # lossless
        assert take.timestamps(cid)[7] == pytest.approx(0.07)
        pois = read_pois(take_dir / cid / "pois.csv")
        assert len(pois[7]) >= 10 and isinstance(pois[7], POIs)
        assert sorted(pois) == list(range(FRAMES))

    offline = tmp_path / "offline" / "capture.trc"
    offline.parent.mkdir()
    code = main(
        [
            "process",
            str(take_dir),
            "--calibration",
            str(take_dir / "calibration.json"),
            "--markerset",
            str(take_dir / "markerset.json"),
            "-o",
            str(offline),
        ]
    )
    assert code == 0, capsys.readouterr().err
    # The rig labels itself from the marker set it records with the take: the same
    # labelling offline, the same markers and numbers (the columns are the marker
    # set's order offline, the scene's order live).
    a, b = read_trc(live), read_trc(offline)
    assert sorted(a.names) == sorted(b.names) and len(a.names) >= 14
    assert a.xyz.shape[0] == FRAMES and np.array_equal(a.time_s, b.time_s)
    order = [b.names.index(n) for n in a.names]
    assert np.array_equal(a.xyz, b.xyz[:, order], equal_nan=True)
    assert np.isfinite(a.xyz).mean() > 0.85


def test_recorder_indices_follow_slots_and_count_everything(tmp_path: Path) -> None:
    rec = TakeRecorder(tmp_path / "t", 50.0, [("a", 8, 6), ("b", 8, 6)], max_frames=5)
    img = np.full((6, 8), 7, np.uint8)
    assert rec.add("a", 10, img, 2.0)  # the first frame fixes the origin: slot 10 = frame 0
    assert not rec.add("b", 9, img, 1.98)  # before the start
    assert rec.add("b", 10, img, 2.001)
    assert not rec.add("a", 10, img, 2.0)  # a duplicate
    assert rec.add("a", 13, img, 2.06)  # a and b lost frames 11, 12 (a) / 11..13 (b)
    assert not rec.done  # a has not reached the last frame (4) yet
    assert not rec.add("a", 15, img, 2.1)  # beyond max_frames
    assert not rec.done
    assert rec.add("b", 14, img, 2.08)  # the last frame
    assert rec.done
    stats = rec.close()
    assert stats.frames == {"a": 2, "b": 2} and stats.duplicates == {"a": 1, "b": 0}
    take = read_take(tmp_path / "t")
    assert take.frame_count == 5
    present = {c: [i for i in range(5) if take.frame_path(c, i)] for c in "ab"}
    assert present == {"a": [0, 3], "b": [0, 4]}  # missing, not shifted
    assert take.timestamps("a") == pytest.approx({0: 0.0, 3: 0.06})
    with pytest.raises(InputError):
        TakeRecorder(tmp_path / "t", 50.0, [("a", 8, 6)])  # not empty


def test_full_pool_drops_and_counts(tmp_path: Path, monkeypatch) -> None:
    import openmocap_studio.runtime.take_recorder as mod

    monkeypatch.setattr(mod, "QUEUE_SECONDS", 0.0)  # capacity: the minimum, 16 frames
    rec = TakeRecorder(tmp_path / "t", 10.0, [("a", 640, 480)], workers=1)
    gate = __import__("threading").Event()
    original = rec.writer.write
    monkeypatch.setattr(rec.writer, "write", lambda *a, **k: (gate.wait(), original(*a, **k)))
    img = np.zeros((480, 640), np.uint8)
    accepted = [rec.add("a", i, img, i / 10) for i in range(20)]
    gate.set()
    stats = rec.close()
    assert accepted == [True] * 16 + [False] * 4
    assert stats.frames == {"a": 16} and stats.dropped == {"a": 4}
