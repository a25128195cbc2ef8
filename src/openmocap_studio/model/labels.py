"""Initial labels: the user's clicks naming POIs in each camera at one frame."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class LabelClick:
    """A name given to the POI nearest to ``(x, y)`` px in one camera."""

    name: str
    x: float
    y: float


@dataclass(frozen=True)
class InitialLabels:
    """``cameras`` maps a camera id to its clicks, all made at frame ``frame``."""

    frame: int = 0
    cameras: dict[str, tuple[LabelClick, ...]] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        """Every name, in first-seen order over cameras."""
        seen: dict[str, None] = {}
        for clicks in self.cameras.values():
            for click in clicks:
                seen.setdefault(click.name, None)
        return list(seen)
