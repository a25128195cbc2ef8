"""Frame-set assembly: by index, by timestamp, late and dead cameras."""

from __future__ import annotations

from openmocap_studio.runtime.frame_sets import CameraReport, FrameSetAssembler


def rep(cam: str, index: int, arrival: float, time_s: float | None = None) -> CameraReport:
    return CameraReport(cam, index, index / 100 if time_s is None else time_s, arrival, object())


def test_complete_when_every_camera_reported() -> None:
    a = FrameSetAssembler(["a", "b"], budget_s=0.05)
    a.add(rep("a", 0, 0.0))
    assert a.pop_ready(0.001) == []
    a.add(rep("b", 0, 0.002))
    (fs,) = a.pop_ready(0.003)
    assert fs.index == 0 and set(fs.reports) == {"a", "b"}


def test_dead_camera_costs_one_budget_then_is_not_waited_for() -> None:
    a = FrameSetAssembler(["a", "b", "dead"], budget_s=0.05)
    out = []
    for i in range(100):
        t = i * 0.01
        a.add(rep("a", i, t))
        a.add(rep("b", i, t))
        out += a.pop_ready(t + 0.001)
    out += a.pop_ready(10.0)
    assert [fs.index for fs in out] == list(range(100))
    assert all(set(fs.reports) == {"a", "b"} for fs in out)
    # Only the first frame sets waited the budget; later ones went at once.
    assert a.skipped == {"a": 0, "b": 0, "dead": 0}
    assert "dead" not in a.waiting_for


def test_camera_gap_does_not_wait_and_late_report_is_skipped() -> None:
    a = FrameSetAssembler(["a", "b"], budget_s=0.05)
    a.add(rep("a", 0, 0.0))
    a.add(rep("b", 0, 0.0))
    a.add(rep("a", 1, 0.01))
    a.add(rep("b", 2, 0.02))  # b dropped frame 1
    a.add(rep("a", 2, 0.02))
    out = a.pop_ready(0.021)
    assert [fs.index for fs in out] == [0, 1, 2]
    assert set(out[1].reports) == {"a"}
    a.add(rep("b", 1, 0.03))  # arrives after its frame set left
    assert a.skipped["b"] == 1


def test_timestamp_sync_matches_within_half_a_period() -> None:
    a = FrameSetAssembler(["a", "b"], budget_s=0.05, sync="timestamp", period_s=0.01)
    for i in range(10):
        a.add(rep("a", 1000 + i, 0.0, time_s=5.0 + i * 0.01 + 0.001))
        a.add(rep("b", 7 + i, 0.0, time_s=5.0 + i * 0.01 + 0.004))
    out = a.pop_ready(0.0)
    assert [fs.index for fs in out] == list(range(9)) or [fs.index for fs in out] == list(range(10))
    assert all(fs.reports["a"].index - fs.reports["b"].index == 993 for fs in out)
