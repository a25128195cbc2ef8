"""The scripted capture's summary: the spec's line last, "overloaded" with the
measured share before it when the machine did not keep up."""

from __future__ import annotations

import time

from openmocap_studio.runtime import capture_controller
from openmocap_studio.runtime.core import MocapCore
from openmocap_studio.runtime.scripted_capture import CaptureSummary, ScriptedCapture


def test_summary_lines_say_overloaded_before_the_summary_line() -> None:
    calm = CaptureSummary("x.trc", 100, 0, 99.5)
    assert calm.lines() == ["x.trc", "100 frames, 0 dropped, 99.5 fps"]
    busy = CaptureSummary("x.trc", 100, 30, 70.0, overloaded_share=0.2308)
    assert busy.lines()[-2:] == [
        "overloaded: 23.1 % of camera frames dropped (the machine did not keep up)",
        "100 frames, 30 dropped, 70.0 fps",
    ]


def test_a_capture_that_does_not_keep_up_is_summarised_as_overloaded(tmp_path, monkeypatch) -> None:
    real_finish = capture_controller.CaptureController._finish

    def slow_finish(self, fs, time_s, *, lockstep=False):
        real_finish(self, fs, time_s, lockstep=lockstep)
        time.sleep(0.03)  # 30 ms a frame set at 100 Hz

    monkeypatch.setattr(capture_controller.CaptureController, "_finish", slow_finish)
    MocapCore.reset_instance()
    core = MocapCore.instance()
    try:
        core.use_synthetic_rig(2, "walking", 100.0, realtime=True, width=160, height=120)
        script = ScriptedCapture(core, output=tmp_path / "x.trc", duration_s=1.0)
        script.start()
        core.start()
        script.wait()
        summary = script.finish()
    finally:
        MocapCore.reset_instance()
    assert summary.overloaded_share is not None and summary.overloaded_share > 0.2
    assert summary.lines()[-2].startswith("overloaded: ")
    assert summary.lines()[-1] == summary.line and summary.dropped > 0
