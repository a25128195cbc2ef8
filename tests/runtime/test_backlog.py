"""The rule that says a free-running capture is behind its cameras (runtime/backlog.py)."""

from __future__ import annotations

import pytest

from openmocap_studio.runtime.backlog import MIN_LAG_S, LagWatch, lag_limit_s

PERIOD_S = 0.01  # 100 Hz


def _decide(watch: LagWatch, times_lags: list[tuple[float, float]]) -> list[bool]:
    return [watch.behind(t, lag) for t, lag in times_lags]


def test_the_lag_limit_is_frame_periods_with_a_floor() -> None:
    assert lag_limit_s(PERIOD_S) == pytest.approx(0.05)
    assert lag_limit_s(0.001) == MIN_LAG_S
    assert lag_limit_s(None) == MIN_LAG_S


def test_an_engine_slower_than_its_cameras_is_behind_once_the_evidence_is_in() -> None:
    # 25 ms per frame set at 100 Hz: the oldest ready frame set ages 15 ms a decision.
    watch = LagWatch(lag_limit_s(PERIOD_S), evidence_s=0.2)
    steps = [(0.025 * k, 0.015 * k) for k in range(20)]
    got = _decide(watch, steps)
    first = got.index(True)
    assert steps[first][0] == pytest.approx(0.2)  # not before evidence_s
    assert all(got[first:])


def test_a_moment_of_slowness_that_is_worked_off_leaves_nothing_out() -> None:
    # The backlog grows to 70 ms over 120 ms, then shrinks: over the limit all along
    # while it shrinks, but never behind (it is being worked off).
    watch = LagWatch(lag_limit_s(PERIOD_S), evidence_s=0.2)
    rising = [(0.01 * k, 0.01 + 0.005 * k) for k in range(13)]
    falling = [(0.12 + 0.003 * k, 0.07 - 0.002 * k) for k in range(1, 16)]
    assert not any(_decide(watch, rising + falling))


def test_a_lag_under_the_limit_is_never_behind_however_long() -> None:
    watch = LagWatch(0.05, evidence_s=0.2)
    assert not any(_decide(watch, [(0.01 * k, 0.049) for k in range(100)]))


def test_reset_forgets_the_evidence() -> None:
    watch = LagWatch(0.05, evidence_s=0.2)
    assert _decide(watch, [(0.0, 0.06), (0.2, 0.07)]) == [False, True]
    watch.reset()
    assert watch.behind(0.21, 0.08) is False  # a new backlog: evidence from now on
    assert watch.behind(0.45, 0.08) is True
