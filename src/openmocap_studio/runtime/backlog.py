"""When a free-running capture is behind its cameras (pure, no threads).

The capture thread asks :meth:`LagWatch.behind` before each frame set while more
than ``MAX_BACKLOG`` frame sets are ready. It is behind (and leaves the oldest out)
only when the oldest ready frame set is older than the lag limit *and* the backlog
has not shrunk over the last ``evidence_s`` seconds. An engine slower than its
cameras is found within that time. A machine that is slow for a moment (another
thread's burst, a neighbour of the VM) is caught up with afterwards: the moment costs
latency, not frames. With 8 live cameras at 100 Hz on 2 cores, such moments (each
frame set taking 10-30 ms for a few hundred ms) let the backlog grow to 27 and 72 ms
in two 30 s runs with nothing left out, and it was worked off by itself; the rule this
replaces (4 decisions in a row without the backlog shrinking) left out 7 to 61 frame
sets in such runs.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

#: Ready frame sets beyond which the oldest may be left out.
MAX_BACKLOG = 3
#: How long the backlog must fail to shrink before frame sets are left out, s.
LAG_EVIDENCE_S = 0.2
#: Ready frame sets older than this many frame periods (at least MIN_LAG_S) mean the
#: engine may be behind.
LAG_PERIODS = 5.0
MIN_LAG_S = 0.03


def lag_limit_s(period_s: float | None) -> float:
    """The age of the oldest ready frame set past which the capture may be behind, s."""
    return max(LAG_PERIODS * (period_s or 0.0), MIN_LAG_S)


@dataclass
class LagWatch:
    """The oldest ready frame set's age over the last decisions with a backlog.

    Args:
        limit_s: a frame set this old (s) when it is ready may mean behind.
        evidence_s: how long the backlog must not shrink before that is so, s.
    """

    limit_s: float
    evidence_s: float = LAG_EVIDENCE_S
    # (time s, lag s) of the decisions since the backlog last was short; the first
    # is the newest one at least evidence_s old (or the oldest there is).
    _seen: collections.deque[tuple[float, float]] = field(default_factory=collections.deque)

    def reset(self) -> None:
        """The backlog is short again (or a catch-up is under way): forget the lags."""
        self._seen.clear()

    def behind(self, now: float, lag: float) -> bool:
        """One decision at ``now`` (s, any monotonic clock), the oldest ready frame
        set ``lag`` s old: True when the capture is behind its cameras (the lag is
        over the limit, and no smaller than it was ``evidence_s`` ago)."""
        seen = self._seen
        seen.append((now, lag))
        while len(seen) > 1 and now - seen[1][0] >= self.evidence_s:
            seen.popleft()
        then, lag_then = seen[0]
        return lag > self.limit_s and now - then >= self.evidence_s and lag >= lag_then
