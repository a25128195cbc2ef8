"""A scripted capture WITH the window (spec §6): ``openmocap-studio --synthetic --duration S
-o OUT`` and ``--take DIR -o OUT`` record, close the window and exit 0 by themselves,
printing the summary line last on stdout, exactly as ``--headless`` does."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PySide6.QtWidgets import QApplication

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.cli import main
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.io.trc import read_trc
from openmocap_studio.runtime.core import MocapCore

pytestmark = pytest.mark.gui

SUMMARY = re.compile(r"^(\d+) frames, (\d+) dropped, (\d+\.\d) fps$")


@pytest.fixture
def studio_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The user's settings are not touched; the core starts fresh and ends reset."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    MocapCore.reset_instance()
    yield tmp_path / "config"
    MocapCore.reset_instance()


def _summary(stdout: str) -> tuple[list[str], int]:
    lines = stdout.splitlines()
    assert lines, "nothing on stdout"
    match = SUMMARY.match(lines[-1])
    assert match, f"the last stdout line is not the summary: {lines[-1]!r}"
    return lines, int(match.group(1))


def _no_window_left() -> bool:
    return not [w for w in QApplication.topLevelWidgets() if isinstance(w, MainWindow)
                and w.isVisible()]  # fmt: skip


def test_synthetic_duration_records_then_exits_by_itself(qapp, studio_config, tmp_path, capsys):
    out = tmp_path / "live.trc"
    code = main(["--synthetic", "--duration", "1", "--cameras", "2", "--fps", "20",
                 "-o", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines, frames = _summary(captured.out)
    assert lines == [str(out), lines[-1]]
    assert frames == 20  # 1 s at 20 fps
    assert read_trc(out).xyz.shape[0] == frames
    assert _no_window_left()
    assert MocapCore.instance().state.value == "idle"
    # A one-off run: its --cameras / --fps are not the next studio's defaults.
    assert not list(studio_config.rglob("settings.json"))


def test_take_is_recorded_once_then_exits(qapp, studio_config, tmp_path, capsys):
    scene = WalkingScene(rate_hz=100.0)
    render_take(scene, SyntheticRig.around(scene, 2), tmp_path / "take", frames=15, workers=2)
    out = tmp_path / "replay.trc"
    raw = tmp_path / "raw"
    code = main(["--take", str(tmp_path / "take"), "-o", str(out), "--record-take", str(raw)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines, frames = _summary(captured.out)
    # The recording, the raw take and its counts, then the summary line, last.
    assert lines[:2] == [str(out), str(raw)] and lines[2].startswith("take: 15 frames")
    assert len(lines) == 4
    assert frames == 15
    assert read_trc(out).xyz.shape[0] == 15
    assert _no_window_left()


def test_an_engine_process_that_cannot_start_falls_back_to_threads(
    qapp, studio_config, tmp_path, capsys, monkeypatch
):
    from openmocap_studio.runtime import remote_core

    def refuse(*args, **kwargs):
        raise remote_core.EngineGone("the capture engine did not start: exit code 1")

    monkeypatch.setattr(remote_core, "RemoteCore", refuse)
    out = tmp_path / "fallback.trc"
    code = main(["--synthetic", "--duration", "1", "--cameras", "2", "--fps", "20",
                 "-o", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "running it in the window's process" in captured.err
    _, frames = _summary(captured.out)
    assert frames == 20 and read_trc(out).xyz.shape[0] == 20
