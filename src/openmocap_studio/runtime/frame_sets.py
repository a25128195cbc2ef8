"""Frame-set assembly: which camera results belong together (pure, no threads).

Cameras are matched by frame index (hardware-synced, synthetic or replayed
cameras), or, for free-running cameras (``sync="timestamp"``), by timestamp:
a result goes to the frame-set slot ``round((time_s - t0) / period)``, i.e. the
nearest slot within half a period.

A frame set is complete when every *live* camera has reported that slot or a
later one (a camera that jumps past a slot dropped that frame: it will not
report it). It goes out anyway once its first result is older than the latency
budget; the cameras it waited for are then *stalled* and not waited for again
until they report, so a dead or late camera costs one budget once, never a
stall of the others. A result for a slot already sent out is late: it is
counted as skipped for its camera and discarded.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class CameraReport:
    """One camera's detected frame, on its way to the capture thread (which tracks
    it in the frame-set engine).

    Attributes:
        camera_id, index, time_s: the frame (index: the camera's frame number).
        arrival: ``time.perf_counter()`` when the frame was read, s.
        pois: the frame's POIs, None when the camera has no such frame (a dropped
            frame of a replayed take).
        detect_s: time spent detecting, s.
        image: the ``(H, W)`` uint8 frame (the panes, the raw take recorder).
    """

    camera_id: str
    index: int
    time_s: float
    arrival: float
    pois: Any
    detect_s: float = 0.0
    image: Any = None


@dataclass
class FrameSet:
    """Reports of one slot: ``reports`` maps camera id → report (missing cameras absent)."""

    index: int
    reports: dict[str, CameraReport] = field(default_factory=dict)
    first_arrival: float = float("inf")
    #: Went out at the end of its budget, without a camera that never reported.
    timed_out: bool = False

    @property
    def time_s(self) -> float:
        """The earliest frame time among the reports (s)."""
        return min((r.time_s for r in self.reports.values()), default=0.0)


class FrameSetAssembler:
    """Groups :class:`CameraReport` s into :class:`FrameSet` s (see the module docstring).

    Args:
        camera_ids: every camera of the rig.
        budget_s: how long a frame set waits for missing cameras, s.
        sync: "index" (the report's index is the slot) or "timestamp".
        period_s: frame period for "timestamp" sync, s.
    """

    def __init__(
        self,
        camera_ids: Sequence[str],
        *,
        budget_s: float,
        sync: str = "index",
        period_s: float | None = None,
    ) -> None:
        if sync not in ("index", "timestamp"):
            raise ValueError(f"sync must be 'index' or 'timestamp', got {sync!r}")
        if sync == "timestamp" and not (period_s and period_s > 0):
            raise ValueError("timestamp sync needs a positive period_s")
        self.camera_ids = list(camera_ids)
        self.budget_s = float(budget_s)
        self.sync = sync
        self.period_s = period_s
        self.skipped = dict.fromkeys(self.camera_ids, 0)
        self.reset()

    def reset(self) -> None:
        """Forget pending slots and the slot origin (after a seek); keeps counts."""
        self._pending: dict[int, FrameSet] = {}
        self._latest = dict.fromkeys(self.camera_ids, -1)
        self._gone: set[str] = set()
        self._stalled: set[str] = set()
        self._emitted = -1
        self._t0: float | None = None

    @property
    def pending(self) -> int:
        """Frame sets still waiting for a camera."""
        return len(self._pending)

    # ------------------------------------------------------------------ input
    def slot(self, report: CameraReport) -> int:
        if self.sync == "index":
            return int(report.index)
        if self._t0 is None:
            self._t0 = report.time_s
        return round((report.time_s - self._t0) / self.period_s)  # type: ignore[operator]

    def mark_gone(self, camera_id: str) -> None:
        """The camera is lost or ended: never wait for it again."""
        self._gone.add(camera_id)

    def mark_back(self, camera_id: str) -> None:
        """A lost camera was reopened: wait for it again."""
        self._gone.discard(camera_id)

    @property
    def waiting_for(self) -> list[str]:
        """Cameras frame sets wait for (not gone, not stalled)."""
        return [c for c in self.camera_ids if c not in self._gone and c not in self._stalled]

    def add(self, report: CameraReport) -> bool:
        """Take one report; False when it came too late (its slot was sent out)."""
        cam = report.camera_id
        key = self.slot(report)
        if key <= self._emitted:
            self.skipped[cam] = self.skipped.get(cam, 0) + 1
            return False
        self._stalled.discard(cam)
        fs = self._pending.get(key)
        if fs is None:
            fs = self._pending[key] = FrameSet(key)
        old = fs.reports.get(cam)
        if old is not None and self.sync == "timestamp":
            # Two frames of one camera in one slot (jitter): keep the one nearer the
            # slot's time, the other is skipped.
            centre = self._t0 + key * self.period_s  # type: ignore[operator]
            if abs(old.time_s - centre) <= abs(report.time_s - centre):
                self.skipped[cam] = self.skipped.get(cam, 0) + 1
                return True
            self.skipped[cam] = self.skipped.get(cam, 0) + 1
        fs.reports[cam] = report
        fs.first_arrival = min(fs.first_arrival, report.arrival)
        self._latest[cam] = max(self._latest.get(cam, -1), key)
        return True

    # ----------------------------------------------------------------- output
    def _complete(self, key: int) -> bool:
        return all(self._latest.get(c, -1) >= key for c in self.waiting_for)

    def pop_ready(self, now: float) -> list[FrameSet]:
        """Frame sets that are complete or out of budget at ``now`` (perf_counter s),
        in slot order."""
        out: list[FrameSet] = []
        for key in sorted(self._pending):
            fs = self._pending[key]
            if self._complete(key):
                pass
            elif now - fs.first_arrival >= self.budget_s:
                fs.timed_out = True
                for cam in self.waiting_for:
                    if self._latest.get(cam, -1) < key:
                        self._stalled.add(cam)
            else:
                break  # later slots wait for this one (frame sets leave in order)
            del self._pending[key]
            self._emitted = key
            out.append(fs)
        return out

    def next_deadline(self) -> float | None:
        """perf_counter time at which the oldest pending frame set runs out of budget."""
        if not self._pending:
            return None
        return self._pending[min(self._pending)].first_arrival + self.budget_s

    def flush(self) -> list[FrameSet]:
        """Every pending frame set, in order (at stop)."""
        out = [self._pending[k] for k in sorted(self._pending)]
        if out:
            self._emitted = out[-1].index
        self._pending.clear()
        return out
