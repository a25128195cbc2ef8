"""Per-stage processing times (the paper's Figure 13), kept as running sums."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

STAGES = ("decode", "detect", "track", "reconstruct", "write")


@dataclass
class StageTimings:
    """Seconds spent in each stage, summed over ``count`` calls of that stage."""

    total_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    count: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STAGES, 0))

    def add(self, stage: str, seconds: float, calls: int = 1) -> None:
        self.total_s[stage] = self.total_s.get(stage, 0.0) + seconds
        self.count[stage] = self.count.get(stage, 0) + calls

    @contextmanager
    def measure(self, stage: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - start)

    def mean_us(self, stage: str) -> float:
        """Mean µs per call of ``stage`` (0 when it never ran)."""
        n = self.count.get(stage, 0)
        return 1e6 * self.total_s.get(stage, 0.0) / n if n else 0.0

    def merge(self, other: StageTimings) -> None:
        for stage, seconds in other.total_s.items():
            self.add(stage, seconds, other.count.get(stage, 0))
