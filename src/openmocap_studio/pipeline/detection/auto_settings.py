"""Detector settings chosen from the images: threshold, blob-area bounds, artefact mask.

A rig nobody tuned (markers 2-40 px across, dim or saturated, a lamp reflection,
hot pixels) must work with no options. From a few frames of one camera:

1. **Background and noise**: the median grey level and the robust spread (MAD)
   of a subsampled frame. A *low* threshold ``background + max(6 sigma, 10)``
   sits safely above the noise; every blob above it is a candidate.
2. **Markers' brightness**: the threshold is a fraction of the way from the
   background to the 25th percentile of the candidates' peaks (the dimmer
   markers count: far markers are dimmer than near ones): the highest fraction
   (0.9 ... 0.5) at which nearly every marker is still a blob of >= 3 px. A high
   threshold keeps neighbouring markers apart; small or dim markers get a lower
   one, down to half the peak (a blurred disk's edge); never below the low one.
3. **Markers' size**: min / max area from the median and 90th percentile of the
   candidates' areas at that threshold (single pixels -- hot pixels -- are never
   markers: min area >= 2 px).
4. **Static artefacts** (with >= 4 frames): hot pixels (1 px) and lamps (larger
   than the largest marker) are refused by the area bounds. A blob found at the
   same place in most frames that the bounds would let through but whose shape
   is not a marker's (a shiny edge, a streak) is masked out. A static blob that
   looks like a marker is kept: an L-frame or a marker at rest is static too.

:class:`AutoTuner` pools frames as a live camera delivers them; :func:`choose`
decides from measured frames at once (offline: frames spread over a take).
Pure numpy + cv2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

#: Blobs of one pixel are hot pixels, never markers.
MIN_MARKER_AREA_PX = 2.0
#: The low threshold is this many noise sigmas above the background ...
NOISE_SIGMAS = 6.0
#: ... and at least this many grey levels above it (clipped black backgrounds).
MIN_CONTRAST = 10.0
#: The threshold sits at one of these fractions of the way from the background to
#: the markers' peak (the highest that keeps the markers, see _highest_safe_threshold);
#: 0.5 is where a blurred disk's edge is.
PEAK_FRACTIONS = (0.9, 0.8, 0.7, 0.6, 0.5)
KEEP_SHARE = 0.97
KEEP_AREA_PX = 3
KEEP_AREA_SHARE = 0.6
#: Percentile of the candidates' peaks taken as "the markers' brightness".
PEAK_PERCENTILE = 25.0
#: A blob covering more than this share of the image is a lit surface, not a marker.
GIANT_SHARE = 0.02
#: Frames sampled per camera (offline, and pooled live before the choice freezes).
SAMPLE_FRAMES = 16
#: Static: seen within this many px in at least this share of the sampled frames.
STATIC_RADIUS_PX = 1.5
STATIC_SHARE = 0.75
MIN_FRAMES_FOR_STATIC = 4


@dataclass(frozen=True)
class Blob:
    """One connected component above the low threshold of a measured frame."""

    x: float
    y: float
    peak: float
    width: int
    height: int
    values: np.ndarray  # (area,) uint8 grey levels of its pixels


@dataclass(frozen=True)
class FrameMeasure:
    """What one frame says about the rig (see :func:`measure`)."""

    width: int
    height: int
    background: float
    noise: float
    low_threshold: int
    blobs: tuple[Blob, ...]


@dataclass(frozen=True)
class AutoChoice:
    """The chosen settings of one camera and what they were chosen from.

    ``threshold`` 0-255, ``min_area_px`` / ``max_area_px`` px, ``mask`` an
    ``(H, W)`` bool array (True = ignored) or None, ``masked`` the number of static
    artefacts it covers; ``background`` / ``noise`` grey levels, ``marker_peak``
    grey level and ``marker_area_px`` px (None when no marker was seen),
    ``frames`` how many frames it rests on.
    """

    threshold: int
    min_area_px: float
    max_area_px: float
    background: float
    noise: float
    marker_peak: float | None
    marker_area_px: float | None
    frames: int
    masked: int = 0
    mask: np.ndarray | None = field(default=None, repr=False, compare=False)

    def summary(self) -> str:
        """One line: what was chosen, and from what."""
        text = (
            f"threshold {self.threshold}, area {self.min_area_px:g}-{self.max_area_px:g} px "
            f"(background {self.background:.0f} ± {self.noise:.1f}"
        )
        if self.marker_peak is None:
            text += ", no markers seen yet: defaults"
        else:
            text += f", markers peak {self.marker_peak:.0f}, ~{self.marker_area_px:.0f} px"
        if self.masked:
            text += f", {self.masked} static artefact{'s' * (self.masked > 1)} masked"
        return text + f"; {self.frames} frame{'s' * (self.frames != 1)})"

    def as_dict(self) -> dict[str, float | int]:
        """The numbers a detector runs with (JSON-ready)."""
        return {
            "threshold": self.threshold,
            "min_area": self.min_area_px,
            "max_area": self.max_area_px,
        }


def background_level(image: np.ndarray) -> tuple[float, float]:
    """``(median, sigma)`` grey levels of a ``(H, W)`` uint8 frame: sigma from the
    median absolute deviation (robust to the markers), at least 0.5. Subsampled
    to about 40 000 pixels, from a histogram (no sort)."""
    step = max(1, int(math.sqrt(image.size / 40_000)))
    counts = np.bincount(image[::step, ::step].ravel(), minlength=256)
    median = _histogram_median(counts)
    # |v - median| per grey level: the MAD from the same histogram.
    spread = np.abs(np.arange(256) - round(median))
    mad = _histogram_median(np.bincount(spread, weights=counts, minlength=256))
    return float(median), max(1.4826 * mad, 0.5)


def _histogram_median(counts: np.ndarray) -> float:
    """The median value of a histogram (``counts[v]`` samples of value v)."""
    cumulative = np.cumsum(counts)
    return float(np.searchsorted(cumulative, 0.5 * cumulative[-1]))


def measure(image: np.ndarray) -> FrameMeasure:
    """The background, noise and every blob above the low threshold of one
    ``(H, W)`` uint8 frame (giant lit areas left out)."""
    image = np.ascontiguousarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"measure needs a (H, W) uint8 image, got {image.shape} {image.dtype}")
    h, w = image.shape
    background, noise = background_level(image)
    low = int(min(250, math.ceil(background + max(NOISE_SIGMAS * noise, MIN_CONTRAST))))
    binary = (image >= low).view(np.uint8)
    # BBDT: the same labels and stats as OpenCV's default (Spaghetti) at a quarter of
    # the cost on marker frames (640x480: 0.8 vs 3.1 ms, OpenCV 5.1, one thread).
    n, labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        binary, 8, cv2.CV_32S, cv2.CCL_BBDT
    )
    giant = GIANT_SHARE * w * h
    blobs: list[Blob] = []
    for c in range(1, n):
        area = stats[c, cv2.CC_STAT_AREA]
        if area > giant:
            continue
        x0, y0 = stats[c, cv2.CC_STAT_LEFT], stats[c, cv2.CC_STAT_TOP]
        bw, bh = stats[c, cv2.CC_STAT_WIDTH], stats[c, cv2.CC_STAT_HEIGHT]
        box = (slice(y0, y0 + bh), slice(x0, x0 + bw))
        v = image[box][labels[box] == c]  # this blob's pixels (a bounding box at a time)
        blobs.append(
            Blob(
                x=float(centroids[c, 0]),
                y=float(centroids[c, 1]),
                peak=float(v.max()),
                width=int(bw),
                height=int(bh),
                values=v,
            )
        )
    return FrameMeasure(w, h, background, noise, low, tuple(blobs))


def _static_flags(frames: Sequence[FrameMeasure]) -> list[np.ndarray]:
    """Per frame, ``(n_blobs,)`` bool: the blob is at the same place in at least
    STATIC_SHARE of the frames."""
    if len(frames) < MIN_FRAMES_FOR_STATIC:
        return [np.zeros(len(f.blobs), bool) for f in frames]
    cell = 2.0 * STATIC_RADIUS_PX
    seen: dict[tuple[int, int], set[int]] = {}
    for i, f in enumerate(frames):
        for b in f.blobs:
            seen.setdefault((int(b.x // cell), int(b.y // cell)), set()).add(i)
    need = STATIC_SHARE * len(frames)
    flags = []
    for f in frames:
        out = np.zeros(len(f.blobs), bool)
        for k, b in enumerate(f.blobs):
            cx, cy = int(b.x // cell), int(b.y // cell)
            where: set[int] = set()
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    where |= seen.get((cx + dx, cy + dy), set())
            out[k] = len(where) >= need
        flags.append(out)
    return flags


def _looks_like_a_marker(blob: Blob, area: float, lo: float, hi: float) -> bool:
    """Marker-sized and round: area in ``[lo, hi]``, bounding box not elongated
    and mostly filled (a disk fills pi/4 of its box)."""
    if not lo <= area <= hi:
        return False
    long_side, short_side = max(blob.width, blob.height), min(blob.width, blob.height)
    if long_side > 2 and long_side > 1.8 * short_side + 1:
        return False
    return len(blob.values) >= 0.45 * blob.width * blob.height or len(blob.values) <= 6


def choose(frames: Sequence[FrameMeasure]) -> AutoChoice:
    """Settings for the camera these measured frames come from (at least one)."""
    if not frames:
        raise ValueError("choose needs at least one measured frame")
    w, h = frames[0].width, frames[0].height
    background = float(np.median([f.background for f in frames]))
    noise = float(np.median([f.noise for f in frames]))
    low = int(np.median([f.low_threshold for f in frames]))
    static = _static_flags(frames)
    blobs = [b for f in frames for b in f.blobs]
    is_static = np.concatenate(static) if blobs else np.zeros(0, bool)
    sized = np.array([len(b.values) >= MIN_MARKER_AREA_PX for b in blobs], bool)
    moving = sized & ~is_static
    # The markers: moving candidates when there are enough of them (a subject in
    # motion), else every candidate (a static scene: an L-frame, a still subject).
    use = moving if moving.sum() >= 5 else sized
    default_max = 0.004 * w * h  # the original's 0.4 % of the image
    if not use.any():
        threshold = int(max(low, round(background + PEAK_FRACTIONS[-1] * (255.0 - background))))
        return AutoChoice(
            min(threshold, 255), MIN_MARKER_AREA_PX, default_max, background, noise,
            None, None, len(frames),
        )  # fmt: skip
    peaks = np.array([b.peak for b, u in zip(blobs, use, strict=True) if u])
    marker_peak = float(np.percentile(peaks, PEAK_PERCENTILE))
    threshold = _highest_safe_threshold(
        [b for b, u in zip(blobs, use, strict=True) if u], background, marker_peak, low
    )
    areas_all = np.array([float(np.count_nonzero(b.values >= threshold)) for b in blobs])
    areas = areas_all[use & (areas_all >= MIN_MARKER_AREA_PX)]
    if not len(areas):
        return AutoChoice(
            threshold, MIN_MARKER_AREA_PX, default_max, background, noise, marker_peak, None,
            len(frames),
        )  # fmt: skip
    # A few giants among the candidates (a reflection in a static scene) must not
    # set the scale: the markers' size is a robust middle of the distribution.
    median = float(np.median(areas))
    core = areas[areas <= 10.0 * median]
    p90 = float(np.percentile(core, 90))
    min_area = max(MIN_MARKER_AREA_PX, math.floor(0.1 * median))
    max_area = float(max(4.0 * p90, 6.0 * median, 30.0))
    mask, masked = _artefact_mask(frames, static, threshold, min_area, max_area)
    return AutoChoice(
        threshold, float(min_area), max_area, background, noise, marker_peak, median,
        len(frames), masked, mask,
    )  # fmt: skip


def _highest_safe_threshold(
    markers: Sequence[Blob], background: float, marker_peak: float, low: int
) -> int:
    """The highest of the thresholds ``background + f (marker_peak - background)``,
    f in PEAK_FRACTIONS, that keeps nearly every marker (KEEP_SHARE of those kept at
    the lowest f) at least KEEP_AREA_PX large, and (median) KEEP_AREA_SHARE of its
    area at the lowest f. High thresholds keep markers that are
    close together apart (their soft edges do not join); small or dim markers need
    a lower one. Never below ``low`` (the noise), never above 255."""
    levels = [
        int(min(max(math.floor(background + f * (marker_peak - background)), low), 255))
        for f in PEAK_FRACTIONS
    ]

    def areas(threshold: int) -> np.ndarray:
        return np.array([np.count_nonzero(b.values >= threshold) for b in markers], float)

    base = areas(levels[-1])
    base_kept = np.count_nonzero(base >= KEEP_AREA_PX)
    for level in levels[:-1]:
        a = areas(level)
        # Nearly every marker still a blob, and most of each one's pixels kept: a
        # marker cut down to its few brightest pixels is found less often and
        # located worse (a dim, small marker has no plateau to cut into).
        kept = np.count_nonzero(a >= KEEP_AREA_PX) >= KEEP_SHARE * base_kept
        if kept and np.median(a / np.maximum(base, 1.0)) >= KEEP_AREA_SHARE:
            return level
    return levels[-1]


def _artefact_mask(
    frames: Sequence[FrameMeasure],
    static: Sequence[np.ndarray],
    threshold: int,
    min_area: float,
    max_area: float,
) -> tuple[np.ndarray | None, int]:
    """``(H, W)`` bool mask over the static blobs the area bounds would not refuse
    but that are not marker-like (their box grown by 2 px), and how many;
    ``(None, 0)`` when there are none. One frame's blobs stand for every frame's
    (they are static)."""
    if len(frames) < MIN_FRAMES_FOR_STATIC:
        return None, 0
    best = max(range(len(frames)), key=lambda i: int(static[i].sum()))
    frame = frames[best]
    w, h = frame.width, frame.height
    mask = np.zeros((h, w), bool)
    count = 0
    for blob, still in zip(frame.blobs, static[best], strict=True):
        area = float(np.count_nonzero(blob.values >= threshold))
        # Only what the area bounds would let through: a blob they refuse anyway (a
        # hot pixel, a lamp) is left unmasked, as a mask there would only cut into
        # the markers passing over it and bias their centroids (measured: 5x the RMS).
        if not still or not min_area <= area <= max_area:
            continue
        if _looks_like_a_marker(blob, area, min_area, max_area):
            continue
        x0 = max(0, int(blob.x - blob.width / 2) - 2)
        y0 = max(0, int(blob.y - blob.height / 2) - 2)
        x1 = min(w, int(blob.x + blob.width / 2) + 3)
        y1 = min(h, int(blob.y + blob.height / 2) + 3)
        mask[y0:y1, x0:x1] = True
        count += 1
    return (mask, count) if count else (None, 0)


class AutoTuner:
    """Pools frames of one live camera and re-chooses as they come.

    ``offer(image, index)`` takes every ``every``-th frame until SAMPLE_FRAMES are
    pooled, and returns a new :class:`AutoChoice` after the 1st, 2nd, 4th, 8th and
    16th (None otherwise); then the choice is frozen, except that a background
    that moved by more than ``max(4 sigma, 8)`` grey levels (a light turned on)
    starts the pooling again. :meth:`restart` does so on request.
    """

    def __init__(self, every: int = 10) -> None:
        self.every = max(1, int(every))
        self._frames: list[FrameMeasure] = []
        self._offered = 0
        self.choice: AutoChoice | None = None

    def restart(self) -> None:
        self._frames = []
        self._offered = 0

    @property
    def settled(self) -> bool:
        return len(self._frames) >= SAMPLE_FRAMES

    def offer(self, image: np.ndarray) -> AutoChoice | None:
        n = self._offered
        self._offered += 1
        if n % self.every:
            return None
        if self.settled:
            if n % (self.every * SAMPLE_FRAMES) == 0 and self._scene_changed(image):
                self.restart()
                self._offered = 1
            else:
                return None
        self._frames.append(measure(image))
        if len(self._frames) & (len(self._frames) - 1) == 0:  # 1, 2, 4, 8, 16
            self.choice = choose(self._frames)
            return self.choice
        return None

    def _scene_changed(self, image: np.ndarray) -> bool:
        if self.choice is None:
            return False
        background, _ = background_level(image)
        c = self.choice
        return abs(background - c.background) > max(4.0 * c.noise, 8.0)


def sample_indices(frame_count: int, count: int = SAMPLE_FRAMES) -> list[int]:
    """``count`` frame indices spread evenly over ``0 .. frame_count - 1``."""
    if frame_count <= 0:
        return []
    if frame_count <= count:
        return list(range(frame_count))
    return sorted({round(i * (frame_count - 1) / (count - 1)) for i in range(count)})
