"""Anonymous 3D reconstruction (pipeline/labelling/anonymous.py): every marker the
cameras see, no names, and no ghosts."""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.labelling.anonymous import AnonymousReconstructor
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs

TARGET = np.array([0.0, 0.0, 1000.0])
#: Two markers side by side at one height (mm): cam1 and cam3, level with them, see
#: both on one epipolar line, so each of cam1's POIs pairs with each of cam3's.
PAIR = np.array([[-40.0, -30.0, 1000.0], [40.0, 30.0, 1000.0]])


def _arrays() -> CameraArrays:
    """cam1 and cam3 level with the markers, cam0 and cam2 above (1280 x 1024 px)."""
    eyes = [
        [3000.0, 300.0, 2800.0],
        [300.0, 3000.0, 1000.0],
        [-3000.0, -300.0, 2800.0],
        [-2500.0, 1700.0, 1000.0],
    ]
    cams = [
        CameraModel.look_at(
            f"cam{c}", np.array(eye), TARGET, focal_px=800.0, width=1280, height=1024
        )
        for c, eye in enumerate(eyes)
    ]
    return CameraArrays(cams)


def _views(arrays: CameraArrays, xyz: np.ndarray) -> list[np.ndarray]:
    px = arrays.project(xyz)  # (C, M, 2)
    return [px[c] for c in range(len(arrays))]


def test_every_marker_is_placed_with_no_names() -> None:
    arrays = _arrays()
    rng = np.random.default_rng(1)
    xyz = TARGET + rng.uniform(-400.0, 400.0, (12, 3))
    points = AnonymousReconstructor(arrays).reconstruct(_views(arrays, xyz))
    assert len(points) == 12 and (points.n_views == 4).all()
    order = np.argsort(points.xyz[:, 0])
    np.testing.assert_allclose(points.xyz[order], xyz[np.argsort(xyz[:, 0])], atol=1e-6)


def test_two_markers_seen_apart_by_two_cameras_only_are_settled_by_the_others() -> None:
    """cam0 sees the pair merged (one large blob between them), cam2 lost it (a
    merged blob too large to be a marker is not detected): only cam1 and cam3 see
    the markers apart, and their POIs pair up both ways."""
    arrays = _arrays()
    px = arrays.project(PAIR)  # (4, 2, 2)
    assert np.abs(px[1, 0, 1] - px[1, 1, 1]) < 1.0  # one epipolar line: ambiguous
    free = [np.zeros((0, 2)), px[1], np.zeros((0, 2)), px[3]]
    anonymous = AnonymousReconstructor(arrays)
    # Without the other cameras' blobs, a two-view match with a rival is left alone.
    assert len(anonymous.reconstruct(free)) == 0
    merged = px[0].mean(axis=0)
    radius = np.linalg.norm(px[0, 0] - px[0, 1]) / 2 + 3.0
    blobs = [
        Blobs(merged[None], np.array([np.pi * radius**2])),
        Blobs(px[1], np.full(2, 30.0)),
        Blobs(np.zeros((0, 2)), np.zeros(0)),
        Blobs(px[3], np.full(2, 30.0)),
    ]
    points = anonymous.reconstruct(free, blobs=blobs)
    assert len(points) == 2 and (points.n_views == 2).all()
    order = np.argsort(points.xyz[:, 0])
    np.testing.assert_allclose(points.xyz[order], PAIR, atol=1e-6)
    # Were cam0's blob large enough to cover a wrong pairing too, nothing is settled.
    huge = [Blobs(merged[None], np.array([np.pi * 2000.0**2])), *blobs[1:]]
    assert len(anonymous.reconstruct(free, blobs=huge)) == 0


def test_a_merged_blob_is_left_out_of_a_point_with_two_clean_views() -> None:
    """In cam0 and cam2 the marker's blob is merged with a neighbour's: its centroid
    sits 1.5 px off (within the tolerance, so it would pull the point)."""
    arrays = _arrays()
    marker = np.array([[120.0, -60.0, 1150.0]])
    px = arrays.project(marker)[:, 0]  # (4, 2)
    seen = px.copy()
    seen[0] += [1.5, 0.0]
    seen[2] += [0.0, -1.5]
    views = [s[None] for s in seen]
    anonymous = AnonymousReconstructor(arrays)
    (pulled,) = anonymous.reconstruct(views).xyz
    assert np.linalg.norm(pulled - marker[0]) > 1.0  # mm
    radius = 5.0  # px, the merged blobs'
    merged = [np.array([radius if c in (0, 2) else np.nan]) for c in range(4)]
    points = anonymous.reconstruct(views, merged=merged)
    assert points.views[0].tolist() == [-1, 0, -1, 0]
    np.testing.assert_allclose(points.xyz[0], marker[0], atol=1e-6)
    # Merged in three of four views: the point keeps them (two clean ones are needed).
    merged = [np.array([radius if c != 1 else np.nan]) for c in range(4)]
    assert (anonymous.reconstruct(views, merged=merged).views[0] >= 0).sum() >= 3


def test_two_clean_views_that_slide_out_of_the_merged_blobs_do_not_replace_them() -> None:
    """cam1 and cam3 see the marker from nearly one direction (a narrow baseline:
    depth is poorly fixed by them), each 1 px off along it; cam0 and cam2, side on,
    see it merged. All four agree within the tolerance; the two clean views alone
    put the point far off in depth, outside the merged blobs: the four are kept."""
    eyes = [
        [3000.0, 0.0, 1000.0],
        [0.0, 3000.0, 1000.0],
        [-3000.0, 0.0, 1000.0],
        [300.0, 3000.0, 1000.0],
    ]
    cams = [
        CameraModel.look_at(f"cam{c}", np.array(e), TARGET, focal_px=800.0, width=1280, height=1024)
        for c, e in enumerate(eyes)
    ]
    arrays = CameraArrays(cams)
    marker = np.array([[0.0, 0.0, 1000.0]])
    px = arrays.project(marker)[:, 0]
    seen = px.copy()
    seen[1] += [1.0, 0.0]
    seen[3] += [-1.0, 0.0]
    views = [v[None] for v in seen]
    merged = [np.array([3.0 if c in (0, 2) else np.nan]) for c in range(4)]
    anonymous = AnonymousReconstructor(arrays)
    (point,) = anonymous.reconstruct(views).xyz  # all four views
    assert np.linalg.norm(point - marker[0]) < 5.0
    kept = anonymous.reconstruct(views, merged=merged)
    assert kept.views[0].tolist() == [0, 0, 0, 0]
    np.testing.assert_allclose(kept.xyz[0], point, atol=1e-9)
