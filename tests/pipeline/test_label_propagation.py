"""Spreading a name seen in one camera to the others (pipeline/label_propagation.py)."""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.label_propagation import propagate_single_view_labels
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays

TARGET = np.array([0.0, 0.0, 1000.0])
MARKER = np.array([[120.0, -80.0, 1100.0]])  # mm


def _rig(n: int = 4) -> Calibration:
    cams = []
    for c in range(n):
        a = 2.0 * np.pi * c / n + 0.3
        eye = np.array([3000.0 * np.cos(a), 3000.0 * np.sin(a), 2000.0 + 150.0 * (c % 2)])
        cams.append(
            CameraModel.look_at(f"cam{c}", eye, TARGET, focal_px=600.0, width=1280, height=1024)
        )
    return Calibration(tuple(cams))


def _spread(lone=None) -> list:
    """The marker named in cam0 only; each other camera has its POI free, plus a far
    one that matches nothing."""
    cal = _rig()
    arrays = CameraArrays(cal.cameras)
    px = arrays.project(MARKER)  # (C, 1, 2)
    points = np.full((4, 1, 2), np.nan)
    points[0, 0] = px[0, 0]
    free = [np.zeros((0, 2))] + [np.array([px[c, 0], [20.0, 30.0]]) for c in (1, 2, 3)]
    return propagate_single_view_labels(cal, arrays, points, free, [0], 1.0, lone=lone)


def _merged_in(*cameras: int):
    """A ``lone`` that says the marker's POI (index 0) is a merged blob in ``cameras``."""

    def lone(c: int, k: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        return ~((c in cameras) & (np.asarray(k) == 0))

    return lone


def test_a_name_seen_in_one_camera_is_placed_where_three_views_agree() -> None:
    (placed,) = _spread()
    assert placed.marker == 0
    assert placed.poi_index == {0: -1, 1: 0, 2: 0, 3: 0}
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=1e-6)


def test_a_merged_blob_is_never_one_of_the_views() -> None:
    # Merged in cam3: placed from the three lone views, at the same point.
    (placed,) = _spread(_merged_in(3))
    assert placed.poi_index == {0: -1, 1: 0, 2: 0}
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=1e-6)
    # Merged in cam2 and cam3: two views left, which any point of a ray satisfies.
    assert _spread(_merged_in(2, 3)) == []
