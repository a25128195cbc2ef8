"""Parameters of the calibrators and of the wand + floor flow (light: no numpy).

One source of names, defaults, help and bounds: ``openmocap-studio calibrate
de|wand|chessboard`` builds its options from these classes before any heavy
library is imported (commands/params_options.py), and the calibration dialog
builds its tabs' fields from them (gui/params_form.py). The fields made with
:func:`~openmocap_studio.pipeline.param_fields.option` are the ones offered; the
others are for scripts and tests. Re-exported by the calibrators' modules
(de.py, wand.py, chessboard.py), which hold the work.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from openmocap_studio.pipeline.calibration.errors import CalibrationError
from openmocap_studio.pipeline.param_fields import is_int, is_number, option

if TYPE_CHECKING:
    from openmocap_studio.model.calibration import Calibration

#: Spec §5 wand: marker positions along it, mm (unequal, so its ends differ).
DEFAULT_WAND_MM = (0.0, 150.0, 500.0)
#: Spec §5 L-frame: marker positions on the floor, mm (corner, long arm, short arm).
DEFAULT_LFRAME_MM = ((0.0, 0.0, 0.0), (400.0, 0.0, 0.0), (0.0, 200.0, 0.0))


# ---------------------------------------------------------------- text <-> value
def parse_inner(text: str, source: str = "--inner") -> tuple[int, int]:
    """``"7x7"`` → (7, 7) (CalibrationError naming ``source`` otherwise)."""
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise CalibrationError(
            f"inner corners must be like 7x7 (columns x rows), got {text!r}", source
        ) from None
    return cols, rows


def inner_text(inner: Sequence[int]) -> str:
    """(7, 7) → ``"7x7"``."""
    return "x".join(str(int(v)) for v in inner)


def parse_mm_list(text: str) -> tuple[float, ...]:
    """``"0,150,500"`` → (0.0, 150.0, 500.0) (ValueError otherwise)."""
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"must be numbers in mm like 0,150,500, got {text!r}") from None


def mm_list_text(values: Sequence[float]) -> str:
    """(0.0, 150.0, 500.0) → ``"0,150,500"``."""
    return ",".join(f"{v:g}" for v in values)


def parse_points(text: str) -> tuple[tuple[float, ...], ...]:
    """``"0,0,0:400,0,0:0,200,0"`` → points, mm (ValueError otherwise)."""
    try:
        return tuple(tuple(float(v) for v in p.split(",")) for p in text.split(":"))
    except ValueError:
        raise ValueError(f"must be x,y,z:x,y,z:... in mm, got {text!r}") from None


def points_text(points: Sequence[Sequence[float]]) -> str:
    """Points → ``"0,0,0:400,0,0:0,200,0"``."""
    return ":".join(mm_list_text(p) for p in points)


# ------------------------------------------------------------------ validation
def _numbers(params: Any, ints: Sequence[str] = (), reals: Sequence[str] = ()) -> None:
    """Check that the ``ints`` fields hold integers and the ``reals`` fields finite
    numbers, and store them as ``int`` / ``float`` (a spin box or numpy gives others)."""
    for names, ok, kind, cast in (
        (ints, is_int, "an integer", int),
        (reals, is_number, "a number", float),
    ):
        for name in names:
            value = getattr(params, name)
            if not ok(value) or not math.isfinite(value):
                raise CalibrationError(f"{name} must be {kind}, got {value!r}", name)
            object.__setattr__(params, name, cast(value))


def _check(checks: Sequence[tuple[bool, str, str]]) -> None:
    """Raise CalibrationError(message, field) for the first ``(ok, message, field)``
    that is not ok."""
    for ok, message, name in checks:
        if not ok:
            raise CalibrationError(message, name)


def check_wand_mm(values: Sequence[float], source: str = "--wand") -> tuple[float, ...]:
    """Wand marker positions, mm: ≥ 2, finite, increasing (CalibrationError naming
    ``source`` otherwise), as floats."""
    wand = tuple(values)
    ok = len(wand) >= 2 and all(is_number(v) and math.isfinite(v) for v in wand)
    if not ok or any(b <= a for a, b in itertools.pairwise(wand)):
        raise CalibrationError(
            "wand spacing needs ≥ 2 increasing positions in mm (like 0,150,500), "
            f"got {[float(v) if is_number(v) else v for v in wand]}",
            source,
        )
    return tuple(float(v) for v in wand)


# ------------------------------------------------------------------ calibrators
#: How a focal bound is shown: px, 0.1 px steps.
_FOCAL: dict[str, Any] = {"metavar": "PX", "unit": "px", "bounds": (1.0, 1e5), "decimals": 1}


@dataclasses.dataclass(frozen=True)
class DEParams:
    """The original dialog's fields (defaults as in OpenMoCap) plus a few of ours.

    Attributes:
        individuals: population size (exactly this many individuals).
        generations: maximum generations.
        differential_variation: DE's F (mutation), 0..2.
        recombination: DE's CR, 0..1.
        focal_min_px, focal_max_px: focal bounds, px (give ±1 % around a
            chessboard focal when it is known).
        max_rotation_deg: bound of each rotation-vector component, degrees.
        translation_range: bound of each translation component of cameras ≥ 2,
            in cam0–cam1 baselines.
        shared_focal: one focal for all cameras (identical cameras).
        polish: refine the best individual with least squares.
        seed: random seed (None: random).
        strategy: scipy DE strategy.
        focal_tolerance: relative 1-sigma focal uncertainty above which the focal
            is reported as not determined.
        reference: ``(i, j, mm)``: correspondences i and j are ``mm`` apart; gives
            a calibration in mm instead of unitless.
        essential_seeds: put the closed-form relative poses (essential matrix at a
            few focals across the bounds) into the initial population. Without
            them DE with 30 individuals falls into the "nearly parallel cameras"
            minimum for cameras 90° apart (the original's failure).
    """

    individuals: int = option(30, "Individuals", metavar="N", bounds=(5, 1000))
    generations: int = option(1000, "Generations", metavar="N", bounds=(1, 100000))
    differential_variation: float = option(
        0.84, "Differential variation (F)", flag="--f", metavar="F", bounds=(0.01, 2.0)
    )
    recombination: float = option(
        0.9, "Recombination (CR)", flag="--cr", metavar="CR", bounds=(0.0, 1.0)
    )
    focal_min_px: float = option(500.0, "Min focal length", flag="--focal-min", **_FOCAL)
    focal_max_px: float = option(1500.0, "Max focal length", flag="--focal-max", **_FOCAL)
    max_rotation_deg: float = option(
        90.0, "Max rotation", flag="--max-rotation", metavar="DEG", unit="°", bounds=(1.0, 180.0)
    )
    translation_range: float = option(
        3.0, "Translation range", metavar="BASELINES", unit="baselines", bounds=(0.1, 100.0)
    )
    shared_focal: bool = option(False, "One focal for all cameras")
    polish: bool = True
    seed: int | None = 0
    strategy: str = "best1bin"
    focal_tolerance: float = 0.02
    reference: tuple[int, int, float] | None = None
    essential_seeds: bool = True

    def __post_init__(self) -> None:
        _numbers(
            self,
            ints=("individuals", "generations"),
            reals=(
                "differential_variation",
                "recombination",
                "focal_min_px",
                "focal_max_px",
                "max_rotation_deg",
                "translation_range",
                "focal_tolerance",
            ),
        )
        f, f_min, f_max = self.differential_variation, self.focal_min_px, self.focal_max_px
        _check(
            [
                (
                    self.individuals >= 5,
                    f"individuals must be ≥ 5, got {self.individuals}",
                    "individuals",
                ),
                (
                    self.generations >= 1,
                    f"generations must be ≥ 1, got {self.generations}",
                    "generations",
                ),
                (
                    0.0 < self.differential_variation <= 2.0,
                    f"differential variation F must be in (0, 2], got {f}",
                    "differential_variation",
                ),
                (
                    0.0 <= self.recombination <= 1.0,
                    f"recombination CR must be in [0, 1], got {self.recombination}",
                    "recombination",
                ),
                (
                    0.0 < f_min <= f_max,
                    f"focal bounds must satisfy 0 < min ≤ max, got {f_min}..{f_max}",
                    "focal_min_px",
                ),
                (
                    0.0 < self.max_rotation_deg <= 180.0,
                    f"max rotation must be in (0, 180] degrees, got {self.max_rotation_deg}",
                    "max_rotation_deg",
                ),
                (
                    self.translation_range > 0,
                    "translation range must be positive",
                    "translation_range",
                ),
            ]
        )


@dataclasses.dataclass(frozen=True)
class WandParams:
    """Settings of the wand calibration.

    Attributes:
        min_samples_per_camera: fewest wand frames a camera must see.
        min_shared_samples: fewest shared frames for a camera pair to be linked.
        min_coverage: fewest fraction of image cells with samples (else an error).
        min_thickness: smallest spread of the wand markers across their best
            plane relative to the largest spread (else "all in one plane").
        max_frames: frames used by the bundle adjustment (spread evenly over
            the take; every frame still counts in the quality report).
        initial_focal_px: starting focal for every camera; None searches it.
        intrinsics: known starting intrinsics per camera id (K, dist), e.g.
            from a chessboard; None: searched and refined.
        fix_intrinsics: hold the given intrinsics instead of refining them.
        k2_min_coverage: k2 is refined only for cameras whose samples cover at
            least this fraction of the image (it is unobservable without the
            corners and would bend the edges); else it stays at its start (0).
        outlier_px: observations further than this from the first solution
            (and than 5 sigma of the residuals' robust scale) are dropped before
            the second pass.
        max_rms_px: a solution worse than this is an error (not converged).
    """

    min_samples_per_camera: int = option(
        30, "Min wand frames per camera", metavar="N", bounds=(1, 1_000_000)
    )
    min_shared_samples: int = 15
    min_coverage: float = option(0.15, "Min image coverage", metavar="0-1", bounds=(0.0, 1.0))
    min_thickness: float = 0.1
    max_frames: int = 1200
    initial_focal_px: float | None = None
    intrinsics: Calibration | None = None
    fix_intrinsics: bool = False
    k2_min_coverage: float = 0.6
    outlier_px: float = 3.0
    max_rms_px: float = option(2.0, "Max RMS", metavar="PX", unit="px", bounds=(0.01, 100.0))

    def __post_init__(self) -> None:
        _numbers(
            self,
            ints=("min_samples_per_camera", "min_shared_samples", "max_frames"),
            reals=("min_coverage", "min_thickness", "k2_min_coverage", "outlier_px", "max_rms_px"),
        )
        if self.initial_focal_px is not None:
            _numbers(self, reals=("initial_focal_px",))
        _check(
            [
                (
                    self.min_samples_per_camera >= 1,
                    "min_samples_per_camera must be ≥ 1",
                    "min_samples_per_camera",
                ),
                (
                    self.min_shared_samples >= 1,
                    "min_shared_samples must be ≥ 1",
                    "min_shared_samples",
                ),
                (self.max_frames >= 1, "max_frames must be ≥ 1", "max_frames"),
                (0.0 <= self.min_coverage <= 1.0, "min_coverage must be in 0..1", "min_coverage"),
                (
                    0.0 <= self.k2_min_coverage <= 1.0,
                    "k2_min_coverage must be in 0..1",
                    "k2_min_coverage",
                ),
                (self.outlier_px > 0, "outlier_px must be positive", "outlier_px"),
                (self.max_rms_px > 0, "max_rms_px must be positive", "max_rms_px"),
                (
                    self.initial_focal_px is None or self.initial_focal_px > 0,
                    "initial_focal_px must be positive",
                    "initial_focal_px",
                ),
            ]
        )


@dataclasses.dataclass(frozen=True)
class ChessboardParams:
    """Board geometry and camera id.

    Attributes:
        inner: inner corners, columns x rows (7x7 for an 8x8 board).
        square_mm: square side, mm.
        camera_id: id written in the calibration file.
    """

    inner: tuple[int, int] = option(
        (7, 7),
        "Inner corners",
        flag="--inner",
        metavar="COLSxROWS",
        parse=parse_inner,
        text=inner_text,
    )
    square_mm: float = option(22.0, "Square", metavar="MM", unit="mm", bounds=(0.1, 1000.0))
    camera_id: str = option("cam0", "Camera id", flag="--id", metavar="ID")

    def __post_init__(self) -> None:
        inner = tuple(self.inner)
        if len(inner) != 2 or not all(is_int(v) and v >= 2 for v in inner):
            raise CalibrationError(
                f"inner corners must be like 7x7 (≥ 2 each), got {self.inner}", "inner"
            )
        object.__setattr__(self, "inner", (int(inner[0]), int(inner[1])))
        _numbers(self, reals=("square_mm",))
        if not self.square_mm > 0:
            raise CalibrationError(
                f"square size must be positive, got {self.square_mm} mm", "square_mm"
            )
        if not isinstance(self.camera_id, str) or not self.camera_id.strip():
            raise CalibrationError("the camera id must be a non-empty name", "camera_id")


# ------------------------------------------------------------ wand + floor flow
@dataclasses.dataclass(frozen=True)
class WandFloorParams:
    """The wand + floor flow's settings (pipeline/calibration/wand_floor.py): the
    wand that was waved and the L-frame that sets the floor.

    Attributes:
        wand_mm: marker positions along the wand, mm, increasing (unequal spacing
            tells its ends apart; 2 markers: the ends only).
        lframe_mm: L-frame layout, mm: corner, long arm, short arm (≥ 3 points
            x,y,z on the floor).
        floor_offset_mm: height of the L-frame's marker centres above the floor, mm.
    """

    wand_mm: tuple[float, ...] = option(
        DEFAULT_WAND_MM,
        "Wand markers (mm)",
        flag="--wand",
        metavar="MM,MM,...",
        parse=parse_mm_list,
        text=mm_list_text,
    )
    lframe_mm: tuple[tuple[float, ...], ...] = option(
        DEFAULT_LFRAME_MM,
        "L-frame layout (mm)",
        flag="--lframe",
        metavar="X,Y,Z:X,Y,Z:...",
        parse=parse_points,
        text=points_text,
    )
    floor_offset_mm: float = option(
        0.0, "Marker height above floor", metavar="MM", unit="mm", bounds=(-1000.0, 1000.0)
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "wand_mm", check_wand_mm(self.wand_mm, "wand_mm"))
        lframe = tuple(tuple(p) for p in self.lframe_mm)
        if len(lframe) < 3 or not all(
            len(p) == 3 and all(is_number(v) and math.isfinite(v) for v in p) for p in lframe
        ):
            raise CalibrationError(
                f"the L-frame needs ≥ 3 points x,y,z in mm, got {points_text(lframe)!r}",
                "lframe_mm",
            )
        object.__setattr__(self, "lframe_mm", tuple(tuple(float(v) for v in p) for p in lframe))
        _numbers(self, reals=("floor_offset_mm",))
