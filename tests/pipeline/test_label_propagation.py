"""Spreading a name seen in one camera to the others (pipeline/label_propagation.py)."""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.label_propagation import (
    confirm_two_view_labels,
    propagate_single_view_labels,
)
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs, borne_out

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


def _named_in_cam0():
    """The marker named in cam0 only; each other camera has its POI free, plus a far
    one that matches nothing: ``(calibration, arrays, px (C, 2) its projections,
    points (C, 1, 2), free)``."""
    cal = _rig()
    arrays = CameraArrays(cal.cameras)
    px = arrays.project(MARKER)[:, 0]  # (C, 2)
    points = np.full((4, 1, 2), np.nan)
    points[0, 0] = px[0]
    free = [np.zeros((0, 2))] + [np.array([px[c], [20.0, 30.0]]) for c in (1, 2, 3)]
    return cal, arrays, px, points, free


def _spread(lone=None) -> list:
    """:func:`_named_in_cam0` spread, with ``lone``."""
    cal, arrays, _, points, free = _named_in_cam0()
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


def _blobs_at(points_px: np.ndarray, area: float = 40.0) -> list[Blobs]:
    """Every camera's POIs: one blob of ``area`` px² at each of ``points_px[c]`` (K, 2)."""
    return [Blobs(np.asarray(p, float).reshape(-1, 2), np.full(len(p), area)) for p in points_px]


def test_two_lone_views_are_taken_where_the_other_cameras_bear_them_out() -> None:
    """Lone in cam1 only (merged in cam2 and cam3: a marker inside a cluster); every
    camera shows a blob where the point lands, so the pair is the marker."""
    cal, arrays, px, points, free = _named_in_cam0()
    # The merged blobs' centroids sit 1.5 px off the marker, between it and a neighbour.
    blobs = _blobs_at([[px[0]], [px[1]], [px[2] + 1.5], [px[3] - 1.5]])
    (placed,) = propagate_single_view_labels(
        cal, arrays, points, free, [0], 1.0, lone=_merged_in(2, 3), blobs=blobs
    )
    assert placed.poi_index == {0: -1, 1: 0}
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=1e-6)


def test_a_pair_that_a_third_camera_sees_as_empty_background_is_a_ghost() -> None:
    cal, arrays, px, points, free = _named_in_cam0()
    # cam3's blob is 30 px away from where the point lands: nothing is there.
    blobs = _blobs_at([[px[0]], [px[1]], [px[2]], [px[3] + [30.0, 0.0]]])
    placed = propagate_single_view_labels(
        cal, arrays, points, free, [0], 1.0, lone=_merged_in(2, 3), blobs=blobs
    )
    assert placed == []
    views = {0: -1, 1: 0}
    assert not borne_out(arrays, MARKER[0], views, blobs, 1.0)
    blobs[3] = _blobs_at([[px[3] + [5.0, 0.0]]])[0]  # radius 3.6 px + 1 px tolerance: short of 5
    assert not borne_out(arrays, MARKER[0], views, blobs, 1.0)
    blobs[3] = _blobs_at([[px[3] + [4.0, 0.0]]])[0]
    assert borne_out(arrays, MARKER[0], views, blobs, 1.0)


def test_three_views_that_meet_where_a_fourth_camera_sees_nothing_are_a_ghost() -> None:
    """A toe's ray in cam0 meets lone blobs of two other markers in cam1 and cam2 (a
    rig seen from render seed 12 did: 55 mm off, 0.7 px residual); cam3 shows only
    background where that point lands."""
    cal, arrays, px, points, free = _named_in_cam0()
    lone = _merged_in(3)  # cam3's POI near it holds two markers: not a view
    blobs = _blobs_at([[px[0]], [px[1]], [px[2]], [px[3] + [30.0, 0.0]]])
    assert propagate_single_view_labels(cal, arrays, points, free, [0], 1.0, lone, blobs) == []
    # With a blob where it lands in cam3 (the merged one), the three views are the marker.
    blobs[3] = _blobs_at([[px[3] + [1.5, 0.0]]])[0]
    (placed,) = propagate_single_view_labels(cal, arrays, points, free, [0], 1.0, lone, blobs)
    assert placed.poi_index == {0: -1, 1: 0, 2: 0}
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=1e-6)


def test_a_two_camera_rig_never_spreads_a_name_even_with_blobs() -> None:
    cal = _rig(2)
    arrays = CameraArrays(cal.cameras)
    px = arrays.project(MARKER)[:, 0]
    points = np.full((2, 1, 2), np.nan)
    points[0, 0] = px[0]
    free = [np.zeros((0, 2)), np.array([px[1]])]
    blobs = _blobs_at([[px[0]], [px[1]]])
    assert propagate_single_view_labels(cal, arrays, points, free, [0], 1.0, blobs=blobs) == []


def test_a_marker_two_trackers_found_again_gets_its_third_view() -> None:
    cal = _rig()
    arrays = CameraArrays(cal.cameras)
    px = arrays.project(MARKER)[:, 0]
    held = np.full((4, 1, 2), np.nan)
    held[0, 0], held[1, 0] = px[0], px[1]
    # cam2: one free POI there (and a far one); cam3: two within tolerance (ambiguous).
    free = [
        np.zeros((0, 2)),
        np.zeros((0, 2)),
        np.array([[20.0, 30.0], px[2] + 0.3]),
        np.array([px[3] + 0.4, px[3] - 0.4]),
    ]
    (placed,) = confirm_two_view_labels(arrays, held, free, [0], 1.0)
    assert placed.poi_index == {0: -1, 1: -1, 2: 1}
    assert placed.views[2] == tuple(free[2][1])
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=2.0)  # 0.3 px off at 3 m

    # A merged blob is no view; nothing else there: the marker stays lost.
    def merged_in_cam2(c: int, k: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        return np.full(len(k), c != 2)

    assert confirm_two_view_labels(arrays, held, free, [0], 1.0, lone=merged_in_cam2) == []


def test_two_held_views_that_are_not_one_marker_get_nothing() -> None:
    cal = _rig()
    arrays = CameraArrays(cal.cameras)
    px = arrays.project(MARKER)[:, 0]
    held = np.full((4, 1, 2), np.nan)
    held[0, 0], held[1, 0] = px[0], px[1] + np.array([0.0, 25.0])  # off its epipolar line
    free = [np.zeros((0, 2)), np.zeros((0, 2)), np.array([px[2]]), np.array([px[3]])]
    assert confirm_two_view_labels(arrays, held, free, [0], 1.0) == []


def test_two_pairs_through_one_ray_are_settled_by_the_other_cameras() -> None:
    """The ray of the name in cam0 meets a lone blob in cam1 (the marker) and, at
    another depth, a lone blob in cam2 (a ghost); the marker is merged in cam2 and
    cam3. Both pairs fit two views; from the other cameras the ghost lands on
    background and the marker on blobs, so the marker's pair is taken — and with
    no blobs to ask, neither is."""
    cal = _rig()
    arrays = CameraArrays(cal.cameras)
    eye0 = np.array([3000.0 * np.cos(0.3), 3000.0 * np.sin(0.3), 2000.0])
    ghost = eye0 + 0.9 * (MARKER[0] - eye0)  # on cam0's ray through the marker
    px = arrays.project(MARKER)[:, 0]
    ghost_px = arrays.project(ghost[None])[:, 0]
    np.testing.assert_allclose(ghost_px[0], px[0], atol=1e-6)
    points = np.full((4, 1, 2), np.nan)
    points[0, 0] = px[0]
    free = [np.zeros((0, 2)), np.array([px[1]]), np.array([ghost_px[2], px[2]]), np.array([px[3]])]

    def lone(c: int, k: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        k = np.asarray(k)
        return ~(((c == 2) & (k == 1)) | ((c == 3) & (k == 0)))  # the marker's merged blobs

    blobs = _blobs_at([[px[0]], [px[1]], [ghost_px[2], px[2]], [px[3]]])
    (placed,) = propagate_single_view_labels(
        cal, arrays, points, free, [0], 1.0, lone=lone, blobs=blobs
    )
    assert placed.poi_index == {0: -1, 1: 0}
    np.testing.assert_allclose(placed.xyz, MARKER[0], atol=1e-6)
    assert propagate_single_view_labels(cal, arrays, points, free, [0], 1.0, lone=lone) == []
