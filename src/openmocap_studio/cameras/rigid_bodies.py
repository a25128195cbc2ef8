"""Rigid bodies flying and turning fast (drones, tools): known marker layouts and
poses, for tests and benchmarks of rigid-body labelling and pose solving."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from openmocap_studio.model.marker_set import MarkerSet, Segment
from openmocap_studio.model.trajectory import MarkerTrajectories


@dataclass(frozen=True)
class Flight:
    """Attributes:
    marker_set: the bodies as a marker set (one rigid segment ``body<b>`` each).
    trajectories: every marker's world position ``(F, M, 3)`` mm.
    rotations: ``(B, F, 3, 3)`` body → world; positions: ``(B, F, 3)`` mm.
    """

    marker_set: MarkerSet
    trajectories: MarkerTrajectories
    rotations: np.ndarray
    positions: np.ndarray


def body_layouts(n_bodies: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Body-frame marker positions ``(K, 3)`` mm, centred: 4-6 markers each, every
    pair 50-250 mm apart (the span of a small drone or a hand tool)."""
    out = []
    for b in range(n_bodies):
        k = 4 + b % 3
        while True:
            pts = rng.uniform(-90, 90, (k, 3))
            d = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(k, 1)]
            if d.min() > 50:
                break
        out.append(pts - pts.mean(axis=0))
    return out


def flying_bodies(n_bodies: int, frames: int, rate_hz: float = 100.0, seed: int = 0) -> Flight:
    """``n_bodies`` bodies flying on Lissajous paths (~1.5 m/s) while turning at
    ~360 °/s about a tumbling axis, 400 mm apart on average, 1.2 m up."""
    rng = np.random.default_rng(seed)
    shapes = body_layouts(n_bodies, rng)
    t = np.arange(frames) / rate_hz
    names: list[str] = []
    segments: list[Segment] = []
    rotations = np.zeros((n_bodies, frames, 3, 3))
    positions = np.zeros((n_bodies, frames, 3))
    for b, shape in enumerate(shapes):
        body_names = [f"body{b}_{i}" for i in range(len(shape))]
        names += body_names
        segments.append(Segment(f"body{b}", tuple(body_names), rigid=True))
        phase = rng.uniform(0, 2 * np.pi, 3)
        centre = np.array([(b - n_bodies / 2) * 400.0, 0.0, 1200.0])
        positions[b] = centre + np.stack(
            [
                500 * np.sin(2.0 * t + phase[0]),
                500 * np.sin(1.5 * t + phase[1]),
                200 * np.sin(2.5 * t + phase[2]),
            ],
            axis=1,
        )
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        wobble = np.stack([np.sin(t), np.cos(1.3 * t), 0.5 * np.sin(0.7 * t)], 1)
        rotations[b] = Rotation.from_rotvec(
            (2 * np.pi * t)[:, None] * axis + 0.5 * wobble
        ).as_matrix()
    xyz = np.concatenate(
        [
            np.einsum("fij,kj->fki", rotations[b], shape) + positions[b][:, None]
            for b, shape in enumerate(shapes)
        ],
        axis=1,
    )
    marker_set = MarkerSet(tuple(names), np.vstack(shapes), tuple(segments))
    return Flight(marker_set, MarkerTrajectories(names, xyz, rate_hz), rotations, positions)
