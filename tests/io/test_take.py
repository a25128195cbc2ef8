"""Take folders: write/read round trip, dropped frames, timestamps, crash safety, bad input."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.image_file import write_gray_image
from openmocap_studio.io.take import TakeWriter, read_frame, read_take, read_timestamps

W, H = 16, 10


def _frame(camera: int, index: int) -> np.ndarray:
    """A frame whose pixels encode (camera, index), so mix-ups show."""
    image = np.full((H, W), (index * 3 + camera * 50) % 256, np.uint8)
    image[0, 0] = camera
    image[1, 1] = index % 256
    return image


def _good_doc(**changes: object) -> dict:
    doc = {
        "format": "openmocap-take",
        "version": 1,
        "fps": 100.0,
        "frame_count": 3,
        "cameras": [
            {"id": "cam0", "width": W, "height": H, "folder": "cam0"},
            {"id": "cam1", "width": W, "height": H, "folder": "cam1"},
        ],
    }
    doc.update(changes)
    return doc


def _make_take(root: Path, doc: dict | str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for cam in ("cam0", "cam1"):
        (root / cam).mkdir(exist_ok=True)
    text = doc if isinstance(doc, str) else json.dumps(doc)
    (root / "take.json").write_text(text)
    return root


# ----------------------------------------------------------------- round trip
def test_round_trip_with_dropped_frame_and_timestamps(tmp_path: Path) -> None:
    take_dir = tmp_path / "take"
    times = {i: 0.5 + i / 120.0 + 1e-4 * (i % 3) for i in range(6)}  # jittered clock
    with TakeWriter(
        take_dir, 120.0, [("cam0", W, H), ("cam1", W, H)], description="unit test", source="synth"
    ) as writer:
        assert json.loads((take_dir / "take.json").read_text())["frame_count"] == 0
        for i in range(6):
            writer.write("cam0", i, _frame(0, i), time_s=times[i])
            if i != 3:  # cam1 dropped frame 3
                writer.write("cam1", i, _frame(1, i))
    take = read_take(take_dir)
    assert take.fps == 120.0 and take.frame_count == 6 and take.complete
    assert take.ids == ["cam0", "cam1"]
    assert take.description == "unit test" and take.source == "synth"
    assert take.created is not None and "T" in take.created
    assert take.camera("cam1").width == W and take.camera("cam1").height == H
    for cam in (0, 1):
        for i in range(6):
            image = read_frame(take, f"cam{cam}", i)
            if cam == 1 and i == 3:
                assert image is None
                assert take.frame_path("cam1", 3) is None
            else:
                np.testing.assert_array_equal(image, _frame(cam, i))
    # cam0 has its clock; cam1 (no times given) falls back to index / fps.
    assert take.camera("cam0").timestamps == "cam0/timestamps.csv"
    assert take.camera("cam1").timestamps is None
    assert take.timestamps("cam0") == times
    assert take.timestamps("cam1") == {i: i / 120.0 for i in range(6)}
    header = (take_dir / "cam0" / "timestamps.csv").read_text().splitlines()[0]
    assert header == "index,time_s"


def test_read_take_accepts_the_json_path_and_other_extensions(tmp_path: Path) -> None:
    root = _make_take(tmp_path / "t", _good_doc())
    write_gray_image(root / "cam0" / "000000.pgm", _frame(0, 0))
    write_gray_image(root / "cam0" / "000001.bmp", _frame(0, 1))
    write_gray_image(root / "cam0" / "000002.tif", _frame(0, 2))
    take = read_take(root / "take.json")
    assert take.path == root
    for i in range(3):
        np.testing.assert_array_equal(read_frame(take, "cam0", i), _frame(0, i))
    assert take.frame_path("cam0", 1).suffix == ".bmp"
    assert read_frame(take, "cam1", 0) is None  # no file: dropped


def test_pgm_writer_and_unknown_keys(tmp_path: Path) -> None:
    with TakeWriter(tmp_path / "t", 30, [("c", W, H)], image_format="pgm") as writer:
        writer.write("c", 0, _frame(0, 0))
    doc = json.loads((tmp_path / "t" / "take.json").read_text())
    doc["future_key"] = {"anything": 1}
    doc["cameras"][0]["lens"] = "unknown key"
    (tmp_path / "t" / "take.json").write_text(json.dumps(doc))
    take = read_take(tmp_path / "t")
    assert take.frame_path("c", 0).name == "000000.pgm"
    np.testing.assert_array_equal(read_frame(take, "c", 0), _frame(0, 0))


def test_threads_write_concurrently(tmp_path: Path) -> None:
    ids = [f"cam{i}" for i in range(4)]
    writer = TakeWriter(tmp_path / "t", 100, [(c, W, H) for c in ids])

    def run(cam: int) -> None:
        for i in range(30):
            writer.write(ids[cam], i, _frame(cam, i), time_s=i / 100)

    threads = [threading.Thread(target=run, args=(c,)) for c in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    writer.close()
    writer.close()  # idempotent
    take = read_take(tmp_path / "t")
    assert take.frame_count == 30
    for cam in range(4):
        assert take.timestamps(ids[cam]) == {i: i / 100 for i in range(30)}
        np.testing.assert_array_equal(read_frame(take, ids[cam], 29), _frame(cam, 29))
    with pytest.raises(ValueError, match="closed"):
        writer.write("cam0", 30, _frame(0, 30))


def test_crash_mid_take_leaves_every_frame_readable(tmp_path: Path) -> None:
    """A writer never closed (killed process): take.json is valid and the frames
    written after its last update are found by scanning."""
    writer = TakeWriter(tmp_path / "t", 10, [("cam0", W, H)], flush_interval_s=3600)
    for i in range(25):  # fps 10: take.json rewritten every 10 frames
        writer.write("cam0", i, _frame(0, i), time_s=i / 10)
    on_disk = json.loads((tmp_path / "t" / "take.json").read_text())
    assert on_disk["complete"] is False and 10 <= on_disk["frame_count"] < 25
    # Simulate a row cut by the kill in timestamps.csv.
    with open(tmp_path / "t" / "cam0" / "timestamps.csv", "a") as handle:
        handle.write("25,2.")
    take = read_take(tmp_path / "t")
    assert not take.complete and take.frame_count == 25
    assert take.timestamps("cam0") == {i: i / 10 for i in range(25)}
    for i in range(25):
        np.testing.assert_array_equal(read_frame(take, "cam0", i), _frame(0, i))


def test_flush_updates_frame_count(tmp_path: Path) -> None:
    writer = TakeWriter(tmp_path / "t", 1000, [("cam0", W, H)], flush_interval_s=3600)
    writer.write("cam0", 0, _frame(0, 0))
    writer.write("cam0", 4, _frame(0, 4))
    writer.flush()
    assert json.loads((tmp_path / "t" / "take.json").read_text())["frame_count"] == 5
    writer.close()


def test_writer_refuses_non_empty_folder_unless_overwrite(tmp_path: Path) -> None:
    root = tmp_path / "t"
    with TakeWriter(root, 10, [("cam0", W, H)]) as writer:
        for i in range(5):
            writer.write("cam0", i, _frame(0, i), time_s=i / 10)
    with pytest.raises(InputError, match=r"t: take folder exists and is not empty"):
        TakeWriter(root, 10, [("cam0", W, H)])
    (root / "notes.txt").write_text("keep me")
    with TakeWriter(root, 10, [("cam0", W, H)], overwrite=True) as writer:
        writer.write("cam0", 0, _frame(0, 7))
        writer.write("cam0", 2, _frame(0, 9))
    take = read_take(root)
    assert take.frame_count == 3
    np.testing.assert_array_equal(read_frame(take, "cam0", 0), _frame(0, 7))
    assert read_frame(take, "cam0", 1) is None  # the old frame 1 is gone, not replayed
    assert take.camera("cam0").timestamps is None
    assert (root / "notes.txt").read_text() == "keep me"


def test_writer_refuses_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="fps must be a positive number"):
        TakeWriter(tmp_path / "a", 0, [("cam0", W, H)])
    with pytest.raises(InputError, match="at least one camera"):
        TakeWriter(tmp_path / "b", 10, [])
    with pytest.raises(InputError, match="appears twice"):
        TakeWriter(tmp_path / "c", 10, [("cam0", W, H), ("cam0", W, H)])
    with pytest.raises(InputError, match="cannot name a folder"):
        TakeWriter(tmp_path / "d", 10, [("../up", W, H)])
    with pytest.raises(InputError, match="image_format"):
        TakeWriter(tmp_path / "e", 10, [("cam0", W, H)], image_format="jpg")
    writer = TakeWriter(tmp_path / "f", 10, [("cam0", W, H)])
    with pytest.raises(InputError, match="unknown camera 'cam9'"):
        writer.write("cam9", 0, _frame(0, 0))
    with pytest.raises(InputError, match=r"expected a \(10, 16\) uint8 image"):
        writer.write("cam0", 0, np.zeros((H, W + 1), np.uint8))
    with pytest.raises(InputError, match="index must be >= 0"):
        writer.write("cam0", -1, _frame(0, 0))
    writer.close()


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ("{not json", r"not valid JSON \(.* at line 1 column 2\)"),
        ("[1, 2]", "must hold a JSON object"),
        (_good_doc(format="openmocap-calibration"), "\"format\" is 'openmocap-calibration'"),
        (_good_doc(version=2), "unsupported version 2; this studio reads version 1"),
        (_good_doc(version="1"), '"version" must be an integer'),
        (_good_doc(fps=0), '"fps" must be positive, got 0'),
        (_good_doc(fps=-25.0), '"fps" must be positive'),
        (_good_doc(fps="fast"), '"fps" must be a finite number'),
        (_good_doc(frame_count=-1), '"frame_count" must be >= 0, got -1'),
        (_good_doc(frame_count=2.5), '"frame_count" must be an integer'),
        (_good_doc(cameras=[]), '"cameras" must be a non-empty list'),
        (
            _good_doc(
                cameras=[
                    {"id": "cam0", "width": W, "height": H, "folder": "cam0"},
                    {"id": "cam0", "width": W, "height": H, "folder": "cam1"},
                ]
            ),
            "camera id 'cam0' appears twice",
        ),
        (
            _good_doc(cameras=[{"id": "cam0", "width": 0, "height": H, "folder": "cam0"}]),
            "camera 'cam0' width must be >= 1, got 0",
        ),
        (
            _good_doc(cameras=[{"id": "cam0", "width": W, "height": "480", "folder": "cam0"}]),
            "camera 'cam0' height must be an integer",
        ),
        (
            _good_doc(cameras=[{"id": "cam0", "width": W, "folder": "cam0"}]),
            "camera 'cam0': missing key \"height\"",
        ),
        (
            _good_doc(cameras=[{"id": "cam0", "width": W, "height": H, "folder": "camX"}]),
            "camera 'cam0': folder 'camX' does not exist",
        ),
        (
            _good_doc(
                cameras=[
                    {"id": "c", "width": W, "height": H, "folder": "cam0", "timestamps": "t.csv"}
                ]
            ),
            "camera 'c': timestamps file 't.csv' does not exist",
        ),
        (_good_doc(cameras=[{"width": W, "height": H}]), 'camera #0: missing key "id"'),
        (_good_doc(description=5), '"description" must be a string'),
    ],
)
def test_bad_take_json_is_refused_naming_it(tmp_path: Path, doc: dict | str, message: str) -> None:
    root = _make_take(tmp_path / "t", doc)
    with pytest.raises(InputError, match=message) as info:
        read_take(root)
    assert str(info.value).startswith(str(root / "take.json") + ": ")


def test_missing_take_json(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nowhere/take.json: file not found"):
        read_take(tmp_path / "nowhere")


def test_missing_format_key(tmp_path: Path) -> None:
    doc = _good_doc()
    del doc["format"]
    root = _make_take(tmp_path / "t", doc)
    with pytest.raises(InputError, match=r"take.json: missing key \"format\""):
        read_take(root)


def test_wrong_size_or_depth_frame_names_the_file(tmp_path: Path) -> None:
    import cv2

    root = _make_take(tmp_path / "t", _good_doc())
    write_gray_image(root / "cam0" / "000000.png", np.zeros((H, W + 2), np.uint8))
    cv2.imwrite(str(root / "cam0" / "000001.png"), np.zeros((H, W), np.uint16))
    take = read_take(root)
    with pytest.raises(InputError, match=r"cam0/000000.png: image is 18x10 px, expected 16x10"):
        read_frame(take, "cam0", 0)
    with pytest.raises(InputError, match=r"cam0/000001.png: image is 16-bit"):
        read_frame(take, "cam0", 1)


def test_damaged_frame_is_dropped_when_the_caller_says_so(tmp_path: Path) -> None:
    root = _make_take(tmp_path / "t", _good_doc())
    for i in range(3):
        write_gray_image(root / "cam0" / f"{i:06d}.png", _frame(0, i))
    cut = root / "cam0" / "000001.png"
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    take = read_take(root)
    # Strict (no on_damaged): the error names the file, camera and frame.
    with pytest.raises(DamagedFrameError, match=r"cam0/000001.png: cannot be decoded") as exc:
        read_frame(take, "cam0", 1)
    assert (exc.value.camera_id, exc.value.index, exc.value.path) == ("cam0", 1, cut)
    seen: list[DamagedFrameError] = []
    assert read_frame(take, "cam0", 1, on_damaged=seen.append) is None
    assert [(e.path, e.camera_id, e.index) for e in seen] == [(cut, "cam0", 1)]
    np.testing.assert_array_equal(read_frame(take, "cam0", 2, on_damaged=seen.append), _frame(0, 2))
    assert len(seen) == 1


def test_wrong_size_frame_is_bad_input_even_when_damage_is_dropped(tmp_path: Path) -> None:
    root = _make_take(tmp_path / "t", _good_doc())
    write_gray_image(root / "cam0" / "000000.png", np.zeros((H, W + 2), np.uint8))
    take = read_take(root)
    seen: list[DamagedFrameError] = []
    with pytest.raises(InputError, match=r"cam0/000000.png: image is 18x10 px"):
        read_frame(take, "cam0", 0, on_damaged=seen.append)
    assert seen == []


def test_bad_timestamps_file_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "timestamps.csv"
    path.write_text("index,time_s\n0,0.0\n1,abc\n2,0.2\n")
    with pytest.raises(InputError, match=r"timestamps.csv: line 3: expected 'index,time_s'"):
        read_timestamps(path)
    path.write_text("frame,t\n0,0.0\n")
    with pytest.raises(InputError, match=r"timestamps.csv: line 1: expected the header"):
        read_timestamps(path)
