"""The display's frame budget (gui/display_budget.py): pure Python, no display."""

from __future__ import annotations

import pytest

from openmocap_studio.gui.display_budget import DisplayBudget


def _run(budget: DisplayBudget, ticks: list[float], busy: set[int] = frozenset()) -> int:
    """Frames drawn over ``ticks`` (s); ticks whose index is in ``busy`` never run."""
    drawn = 0
    for i, t in enumerate(ticks):
        if i in busy:
            continue
        if budget.due(t):
            budget.spend()
            drawn += 1
    return drawn


def test_steady_ticks_at_60_draw_30_a_second():
    ticks = [i / 60.0 for i in range(600)]  # 10 s
    assert _run(DisplayBudget(30.0, 6.0), ticks) == pytest.approx(300, abs=2)


def test_frames_lost_to_a_busy_gui_are_made_up():
    ticks = [i / 60.0 for i in range(600)]
    # The GUI thread blocked 50 ms of every 100 ms: 3 of every 6 ticks never run.
    busy = {i for i in range(600) if i % 6 < 3}
    assert _run(DisplayBudget(30.0, 6.0), ticks, busy) == pytest.approx(300, abs=3)


def test_catch_up_is_bounded_by_the_burst():
    budget = DisplayBudget(30.0, 6.0)
    assert budget.due(0.0)
    budget.spend()
    # Nothing drawn for 10 s (nothing new, or a long stall): at most 6 frames owed.
    drawn = _run(budget, [10.0 + i / 60.0 for i in range(12)])
    assert drawn <= 6 + 6  # the burst, plus what 0.2 s of ticks earn
    assert budget.tokens <= 6.0


def test_a_budget_of_one_makes_up_nothing():
    """The 3D view's budget (burst 1): with the GUI thread blocked half the time it
    draws on every other free tick, the panes' budget on each of them."""
    ticks = [i / 60.0 for i in range(600)]
    busy = {i for i in range(600) if i % 6 < 3}
    panes, gl = DisplayBudget(30.0, 6.0), DisplayBudget(30.0, 1.0)
    drawn_panes = drawn_gl = 0
    for i, t in enumerate(ticks):
        if i in busy or not panes.due(t):
            continue
        panes.spend()
        drawn_panes += 1
        if gl.due(t):
            gl.spend()
            drawn_gl += 1
    assert drawn_panes == pytest.approx(300, abs=3)
    assert drawn_gl == pytest.approx(200, abs=3)  # 2 of the 3 free ticks in 100 ms
    assert gl.tokens <= 1.0


def test_bad_rate_is_refused():
    with pytest.raises(ValueError, match="positive"):
        DisplayBudget(0.0, 1.0)
