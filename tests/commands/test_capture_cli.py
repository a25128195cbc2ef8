"""Headless capture in a subprocess with no display at all."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from openmocap_studio.cameras.scenes import WALKING_MARKERS
from openmocap_studio.io.trc import read_trc


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "QT_QPA_PLATFORM")}
    return subprocess.run(
        [sys.executable, "-m", "openmocap_studio.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_headless_synthetic_capture_without_a_display(tmp_path: Path) -> None:
    out = tmp_path / "take.trc"
    r = run_cli("--headless", "--synthetic", "--duration", "1.5", "--cameras", "3",
                "--fps", "40", "-o", str(out), cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == str(out)
    # The summary line last (spec §6); before it, on a machine too busy to keep up,
    # the "overloaded: x %" line (this test checks behaviour, not speed).
    assert lines[-1].startswith("60 frames, ") and "dropped" in lines[-1] and "fps" in lines[-1]
    assert len(lines) == 2 or (len(lines) == 3 and lines[1].startswith("overloaded: "))
    assert "capture:" in r.stderr
    trc = read_trc(out)
    assert trc.xyz.shape[0] == 60 and trc.rate_hz == 40
    assert set(trc.names) <= set(WALKING_MARKERS) and len(trc.names) >= 15
    assert list(trc.names) == [n for n in WALKING_MARKERS if n in trc.names]


def test_headless_take_replay_and_bad_input(tmp_path: Path) -> None:
    take = tmp_path / "walk"
    r = subprocess.run(
        [sys.executable, "-m", "openmocap_studio.cli", "synth", "walking", str(take),
         "--cameras", "3", "--frames", "30", "-q"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = run_cli("--headless", "--take", str(take), "-o", str(tmp_path / "o.trc"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert read_trc(tmp_path / "o.trc").xyz.shape[0] == 30
    r = run_cli("--headless", "--synthetic", cwd=tmp_path)
    assert r.returncode == 2 and "-o" in r.stderr
    r = run_cli("--headless", "--take", str(tmp_path / "none"), "-o", "x.trc", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
