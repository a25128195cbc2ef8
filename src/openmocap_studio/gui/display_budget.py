"""How many frames the display may draw: an average rate, caught up after a stall.

The window's timer ticks at the display's top rate (60 Hz); :class:`DisplayBudget`
says on which ticks a frame may be drawn so that, on average, ``hz`` frames a
second are (a token bucket). When the GUI thread was held up (a slow slot, a
dialog's layout, a garbage collection), the frames it could not draw are made
up on the next ticks, one per tick and at most ``burst`` of them, each showing
the latest snapshot (nothing is queued: a made-up frame is a newer frame, not an
old one). So a window at 30 Hz whose GUI thread is blocked half of every 100 ms
still shows 30 new frames a second, drawn in the half it is free, instead of 20.
Pure Python: no Qt.
"""

from __future__ import annotations

#: A frame may be drawn once this much of a frame's budget has accrued: timer
#: ticks are a little irregular, and without slack a tick 1 ms early would wait a
#: whole tick more. (The average stays exact: a frame always costs 1.)
SLACK = 0.25


class DisplayBudget:
    """Frames allowed at ``hz`` per second on average, with at most ``burst``
    frames made up after a stall.

    Args:
        hz: frames per second on average (> 0).
        burst: the most frames that may be owed (>= 1).
    """

    def __init__(self, hz: float, burst: float) -> None:
        if not hz > 0:
            raise ValueError(f"display rate must be positive, got {hz!r}")
        self.hz = float(hz)
        self.burst = max(1.0, float(burst))
        self.tokens = 1.0
        self._last: float | None = None

    def due(self, now: float) -> bool:
        """Whether a frame may be drawn at ``now`` (s, monotonic); accrues the
        budget since the last call. Call :meth:`spend` when one was drawn."""
        if self._last is not None and now > self._last:
            self.tokens = min(self.burst, self.tokens + (now - self._last) * self.hz)
        self._last = now
        return self.tokens >= 1.0 - SLACK

    def spend(self) -> None:
        """A frame was drawn."""
        self.tokens -= 1.0
