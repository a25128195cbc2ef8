"""3D tracks of the points nobody has named yet: constant-velocity Kalman filters,
one global assignment per frame set, carried across dropped frames by frame index.

A labeller names a track only once it has been seen in a few frame sets in a row
(a ghost — two rays of different markers crossing — rarely moves like a marker),
and a point whose track it already named stays named.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Imported on the first assignment (scipy.optimize costs ~0.5 s of start-up).
from openmocap_studio.pipeline.tracking.association import linear_sum_assignment


@dataclass(frozen=True)
class TrackParams:
    """Attributes:
    gate_mm: a point this far from a track's prediction does not continue it.
    max_gap_frames: a track not seen for more frames than this ends.
    accel_mm_per_frame2: the process noise (how hard a marker may accelerate).
    noise_mm: the measurement noise of a reconstructed point.
    """

    gate_mm: float = 40.0
    max_gap_frames: int = 10
    accel_mm_per_frame2: float = 5.0
    noise_mm: float = 1.0


class PointTracks:
    """Constant-velocity Kalman tracks of anonymous 3D points (per axis; the axes
    are independent with this model, so each track keeps a 2×2 covariance).

    State per track: position ``(T, 3)`` mm, velocity ``(T, 3)`` mm/frame, the
    shared covariance ``(T, 2, 2)``, the frame last seen, the frames seen in a row
    (``hits``) and an id that never repeats."""

    def __init__(self, params: TrackParams | None = None) -> None:
        self.params = params or TrackParams()
        self.ids = np.zeros(0, np.int64)
        self.pos = np.zeros((0, 3))
        self.vel = np.zeros((0, 3))
        self.cov = np.zeros((0, 2, 2))
        self.last = np.zeros(0, np.int64)
        self.hits = np.zeros(0, np.int64)
        self._next_id = 0

    def __len__(self) -> int:
        return len(self.ids)

    def predict(self, index: int) -> np.ndarray:
        """``(T, 3)`` mm: where each track should be at frame ``index``."""
        dt = (index - self.last).astype(np.float64)
        return self.pos + self.vel * dt[:, None]

    def update(self, xyz: np.ndarray, index: int) -> np.ndarray:
        """Take frame ``index``'s points ``(P, 3)`` mm → ``(P,)`` int64 track id of each
        (new points start tracks; tracks not continued coast, then end)."""
        p = self.params
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        n_tracks, n_points = len(self), len(xyz)
        assigned = np.full(n_points, -1, np.int64)
        if n_tracks and n_points:
            predicted = self.predict(index)
            d = np.linalg.norm(predicted[:, None, :] - xyz[None, :, :], axis=2)
            cost = np.where(d < p.gate_mm, d, 1e9)
            rows, cols = linear_sum_assignment(cost)
            ok = cost[rows, cols] < 1e9
            rows, cols = rows[ok], cols[ok]
            self._correct(rows, xyz[cols], index)
            assigned[cols] = rows
        seen = np.zeros(n_tracks, bool)
        seen[assigned[assigned >= 0]] = True
        self.hits[~seen & (self.last < index)] = 0
        # End the tracks lost too long.
        alive = (index - self.last) <= p.max_gap_frames
        remap = np.append(np.cumsum(alive) - 1, -1)  # the last entry: "none"
        assigned = remap[np.where(assigned >= 0, assigned, n_tracks)]
        self._keep(alive)
        new = np.flatnonzero(assigned < 0)
        if len(new):
            first = len(self)
            self._append(xyz[new], index)
            assigned[new] = first + np.arange(len(new))
        return self.ids[assigned]

    def _correct(self, rows: np.ndarray, z: np.ndarray, index: int) -> None:
        p = self.params
        dt = (index - self.last[rows]).astype(np.float64)
        # Predict the covariance over dt frames (white acceleration), per track.
        q = p.accel_mm_per_frame2**2
        cov = self.cov[rows]
        f = np.zeros((len(rows), 2, 2))
        f[:, 0, 0] = f[:, 1, 1] = 1.0
        f[:, 0, 1] = dt
        cov = f @ cov @ f.transpose(0, 2, 1)
        cov[:, 0, 0] += q * dt**4 / 4
        cov[:, 0, 1] += q * dt**3 / 2
        cov[:, 1, 0] += q * dt**3 / 2
        cov[:, 1, 1] += q * dt**2
        pos = self.pos[rows] + self.vel[rows] * dt[:, None]
        s = cov[:, 0, 0] + p.noise_mm**2
        k0, k1 = cov[:, 0, 0] / s, cov[:, 1, 0] / s
        innovation = z - pos
        self.pos[rows] = pos + k0[:, None] * innovation
        self.vel[rows] = self.vel[rows] + k1[:, None] * innovation
        new = cov.copy()
        new[:, 0, 0] = (1 - k0) * cov[:, 0, 0]
        new[:, 0, 1] = (1 - k0) * cov[:, 0, 1]
        new[:, 1, 0] = cov[:, 1, 0] - k1 * cov[:, 0, 0]
        new[:, 1, 1] = cov[:, 1, 1] - k1 * cov[:, 0, 1]
        self.cov[rows] = new
        self.last[rows] = index
        self.hits[rows] += 1

    def _append(self, xyz: np.ndarray, index: int) -> None:
        n = len(xyz)
        p = self.params
        cov = np.zeros((n, 2, 2))
        cov[:, 0, 0] = p.noise_mm**2
        cov[:, 1, 1] = (p.gate_mm / 2) ** 2  # velocity unknown
        self.ids = np.concatenate([self.ids, self._next_id + np.arange(n)])
        self._next_id += n
        self.pos = np.concatenate([self.pos, xyz])
        self.vel = np.concatenate([self.vel, np.zeros((n, 3))])
        self.cov = np.concatenate([self.cov, cov])
        self.last = np.concatenate([self.last, np.full(n, index, np.int64)])
        self.hits = np.concatenate([self.hits, np.ones(n, np.int64)])

    def _keep(self, mask: np.ndarray) -> None:
        self.ids, self.pos, self.vel = self.ids[mask], self.pos[mask], self.vel[mask]
        self.cov, self.last, self.hits = self.cov[mask], self.last[mask], self.hits[mask]

    def hits_of(self, track_ids: np.ndarray) -> np.ndarray:
        """``(P,)`` frames seen in a row of each track id (0 for an unknown id)."""
        where = {int(t): i for i, t in enumerate(self.ids)}
        return np.array([self.hits[where[int(t)]] if int(t) in where else 0 for t in track_ids])
