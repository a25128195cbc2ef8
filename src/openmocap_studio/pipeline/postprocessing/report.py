"""What a post-processing step changed, for the CLI, the studio's undo list and tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ChangeReport:
    """The samples one operation changed.

    Attributes:
        operation: ``"spline fill"``, ``"rigid fill"``, ``"despike"``, ``"low-pass"``.
        names: the M marker names.
        changed: ``(F, M)`` bool, samples whose value changed (filled, removed or filtered).
        skipped: human-readable reasons for gaps or markers left alone (a gap over the
            limit, no rigid donors, a segment too short to filter).
        max_change_mm: ``(M,)`` largest displacement of a changed, still-present sample
            (filters); 0 where none.
        details: per-marker notes (e.g. the donors used for a rigid fill).
    """

    operation: str
    names: list[str]
    changed: np.ndarray
    skipped: list[str] = field(default_factory=list)
    max_change_mm: np.ndarray | None = None
    details: dict[str, str] = field(default_factory=dict)

    @property
    def n_changed(self) -> int:
        return int(self.changed.sum())

    def per_marker(self) -> dict[str, int]:
        """``{name: samples changed}`` for the markers that changed."""
        counts = self.changed.sum(axis=0)
        return {n: int(c) for n, c in zip(self.names, counts, strict=True) if c}

    def summary(self) -> str:
        """One line: ``"spline fill: 42 samples in 3 markers (LKNE 20, ...); 1 gap skipped"``."""
        parts = sorted(self.per_marker().items(), key=lambda kv: -kv[1])
        listed = ", ".join(f"{n} {c}" for n, c in parts[:6]) + (", ..." if len(parts) > 6 else "")
        text = f"{self.operation}: {self.n_changed} samples in {len(parts)} markers"
        if parts:
            text += f" ({listed})"
        if self.max_change_mm is not None and self.n_changed:
            text += f", largest change {float(np.max(self.max_change_mm)):.2f} mm"
        if self.skipped:
            text += f"; {len(self.skipped)} left alone"
        return text
