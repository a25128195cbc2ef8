"""What the other cameras say of a point (pipeline/reconstruction/view_evidence.py)."""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs, borne_out, refuted

POINT = np.array([100.0, -50.0, 1100.0])  # mm


def _arrays(n: int = 3) -> CameraArrays:
    cams = []
    for c in range(n):
        a = 2.0 * np.pi * c / n
        eye = np.array([3000.0 * np.cos(a), 3000.0 * np.sin(a), 2000.0])
        cams.append(
            CameraModel.look_at(
                f"cam{c}", eye, np.array([0.0, 0.0, 1000.0]), focal_px=600.0, width=640, height=480
            )
        )
    return CameraArrays(cams)


def _blobs(xy: np.ndarray, area: float = 40.0) -> Blobs:
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return Blobs(xy, np.full(len(xy), area))


def test_a_blob_within_its_radius_plus_the_tolerance_bears_a_point_out() -> None:
    arrays = _arrays()
    px = arrays.project(POINT[None])[:, 0]
    radius = np.sqrt(40.0 / np.pi)  # 3.57 px
    views = {0, 1}

    def with_cam2_blob_at(dx: float) -> list[Blobs]:
        return [_blobs(px[0]), _blobs(px[1]), _blobs(px[2] + [dx, 0.0])]

    assert borne_out(arrays, POINT, views, with_cam2_blob_at(radius + 0.9), 1.0)
    assert not borne_out(arrays, POINT, views, with_cam2_blob_at(radius + 1.1), 1.0)
    # No blob at all in a camera that should see the point: refuted.
    assert not borne_out(arrays, POINT, views, [_blobs(px[0]), _blobs(px[1]), _blobs([])], 1.0)


def test_cameras_that_cannot_see_the_point_say_nothing() -> None:
    arrays = _arrays()
    # Behind camera 2 (past its centre, away from where it looks): no evidence at all,
    # and a point with no camera left to bear it out is not borne out.
    eye = arrays.project(np.array([[3500.0, 0.0, 2100.0]]))[:, 0]
    assert not np.isfinite(eye[0]).all()
    behind = np.array([3500.0, 0.0, 2100.0])
    empty = [_blobs([]), _blobs([]), _blobs([])]
    assert not borne_out(arrays, behind, {1, 2}, empty, 1.0)
    # Outside camera 2's image (below it): camera 1 alone bears it out.
    low = np.array([-1000.0, -1700.0, 1000.0])
    p = arrays.project(low[None])[:, 0]
    assert p[2, 1] >= 480
    assert borne_out(arrays, low, {0}, [_blobs([]), _blobs(p[1]), _blobs([])], 1.0)


def test_a_point_is_refuted_when_most_cameras_left_show_nothing_there() -> None:
    arrays = _arrays(4)
    px = arrays.project(POINT[None])[:, 0]
    blob_at = [_blobs(p) for p in px]
    # Made of cam0 and cam1; cam2 and cam3 are left.
    assert not refuted(arrays, POINT, {0, 1}, blob_at, 1.0)
    # One shows nothing there, one a blob (a marker the body hides from one camera).
    assert not refuted(arrays, POINT, {0, 1}, [*blob_at[:3], _blobs([])], 1.0)
    # Both show nothing: a ghost.
    assert refuted(arrays, POINT, {0, 1}, [*blob_at[:2], _blobs([]), _blobs([])], 1.0)
    # Made of three views, the one camera left shows nothing: refuted.
    assert refuted(arrays, POINT, {0, 1, 2}, [*blob_at[:3], _blobs(px[3] + 30.0)], 1.0)
    # Every camera made it: nothing can refute it.
    assert not refuted(arrays, POINT, {0, 1, 2, 3}, [_blobs([])] * 4, 1.0)
