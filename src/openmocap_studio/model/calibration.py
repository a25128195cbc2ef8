"""A set of calibrated cameras sharing one world frame."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from openmocap_studio.model.camera_model import CameraModel

UNITS = ("mm", "m", "unitless")


@dataclass(frozen=True)
class Calibration:
    """Cameras in a common world frame (``x_cam = R X + t``, t in ``units``).

    ``cameras`` keeps file order; look cameras up by id with :meth:`camera`.
    """

    cameras: tuple[CameraModel, ...]
    units: str = "mm"
    rms_reprojection_px: float | None = None
    method: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cameras", tuple(self.cameras))
        if self.units not in UNITS:
            raise ValueError(f"units must be one of {', '.join(UNITS)}, got {self.units!r}")
        ids = [c.id for c in self.cameras]
        if len(set(ids)) != len(ids):
            raise ValueError(f"camera ids are not unique: {ids}")

    @property
    def ids(self) -> list[str]:
        return [c.id for c in self.cameras]

    def camera(self, camera_id: str) -> CameraModel:
        for cam in self.cameras:
            if cam.id == camera_id:
                return cam
        raise KeyError(camera_id)

    def __contains__(self, camera_id: object) -> bool:
        return any(c.id == camera_id for c in self.cameras)

    def __iter__(self) -> Iterator[CameraModel]:
        return iter(self.cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def subset(self, camera_ids: list[str]) -> Calibration:
        """The calibration of these cameras, in the given order (KeyError if one is missing)."""
        return Calibration(
            tuple(self.camera(i) for i in camera_ids),
            self.units,
            self.rms_reprojection_px,
            self.method,
            dict(self.extra),
        )
