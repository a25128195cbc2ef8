"""``openmocap-studio --headless --synthetic --record-take DIR``: the raw take, headless."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from openmocap_studio.io.detector_settings_file import read_detector_settings
from openmocap_studio.io.take import read_take
from openmocap_studio.io.trc import read_trc


def test_headless_record_take_and_process_it(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "QT_QPA_PLATFORM")}
    take_dir = tmp_path / "take"
    cmd = [sys.executable, "-m", "openmocap_studio.cli"]
    r = subprocess.run(
        [*cmd, "--headless", "--synthetic", "--duration", "1", "--cameras", "2", "--fps", "30",
         "--record-take", str(take_dir), "--take-format", "pgm"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == str(take_dir)
    assert r.stdout.splitlines()[1].startswith("take: 30 frames")
    take = read_take(take_dir)
    assert take.complete and take.frame_count == 30 and take.ids == ["cam0", "cam1"]
    assert take.frame_path("cam0", 0).suffix == ".pgm"
    # The rig names its markers itself: the take carries its marker set (and the
    # labels its trackers held at the end, when it had named some by then: a
    # 1 s capture on a cold machine may not have).
    for name in ("calibration.json", "markerset.json", "cam0/pois.csv", "cam1/timestamps.csv"):
        assert (take_dir / name).is_file(), name
    # The detector settings the cameras ran with travel with the take.
    recorded = read_detector_settings(take_dir)
    assert recorded is not None and recorded.name == "threshold-cc"
    assert recorded.params["threshold"] == "auto" and sorted(recorded.cameras) == ["cam0", "cam1"]
    assert all(0 < c["threshold"] <= 255 and c["min_area"] >= 2 for c in recorded.cameras.values())
    out = tmp_path / "again.trc"
    r = subprocess.run(
        [*cmd, "process", str(take_dir), "--calibration", str(take_dir / "calibration.json"),
         *(["--labels", str(take_dir / "labels.json")] if (take_dir / "labels.json").is_file()
           else []),
         "--markerset", str(take_dir / "markerset.json"), "-o", str(out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "detector cam" not in r.stderr  # the recorded settings, nothing chosen again
    trc = read_trc(out)
    assert trc.xyz.shape[0] == 30 and len(trc.names) >= 14


def test_headless_needs_an_output_or_a_take(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "openmocap_studio.cli", "--headless", "--synthetic"],
        cwd=tmp_path, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2 and "--record-take" in r.stderr


def test_headless_summary_line_is_last_with_a_take_too(tmp_path: Path) -> None:
    """-o and --record-take: the recording, the take and its counts, the summary last."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "QT_QPA_PLATFORM")}
    out, take_dir = tmp_path / "live.csv", tmp_path / "take"
    r = subprocess.run(
        [sys.executable, "-m", "openmocap_studio.cli", "--headless", "--synthetic",
         "--duration", "1", "--cameras", "2", "--fps", "20", "-o", str(out),
         "--record-take", str(take_dir), "--take-format", "pgm"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[:2] == [str(out), str(take_dir)] and lines[2].startswith("take: 20 frames")
    assert len(lines) == 4 and lines[3].startswith("20 frames, ") and lines[3].endswith(" fps")
