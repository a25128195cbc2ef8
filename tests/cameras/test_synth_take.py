"""render_take: a take folder with its true calibration, labels and 3D ground truth."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene, WalkingScene, WandScene
from openmocap_studio.cameras.synth_take import initial_labels, render_take
from openmocap_studio.errors import InputError
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.io.trc import read_trc

WALK = "opensim_gait2354_subject01_walk1.trc"


@pytest.fixture(scope="module")
def walk() -> TrajectoryScene:
    return TrajectoryScene.from_file(Path(__file__).resolve().parents[1] / "data" / WALK)


def blob_centroid(image: np.ndarray, x: float, y: float, radius: float) -> np.ndarray:
    """Background-subtracted intensity-weighted centroid within ``radius`` of (x, y)."""
    ys, xs = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    inside = np.hypot(xs - x, ys - y) <= radius
    weights = np.clip(image[inside] - 20.0, 0.0, None)  # background 12 + 4 sigma of noise
    return np.array([(weights * xs[inside]).sum(), (weights * ys[inside]).sum()]) / weights.sum()


def test_take_reads_back_with_true_labels(walk: TrajectoryScene, tmp_path: Path) -> None:
    rig = SyntheticRig.around(walk, 3)
    calls: list[tuple[int, int]] = []
    result = render_take(
        walk, rig, tmp_path / "take", frames=12, seed=4, progress=lambda d, t: calls.append((d, t))
    )
    assert result.n_frames == 12 and result.n_cameras == 3 and result.n_images == 36
    assert calls[-1] == (36, 36) and all(d <= t for d, t in calls)
    for path in (result.take_json, result.calibration_path, result.labels_path):
        assert path.parent == tmp_path / "take" and path.is_file()
    assert result.ground_truth_path.parent == tmp_path / "take"

    take = read_take(result.take_dir)
    assert take.ids == ["cam0", "cam1", "cam2"]
    assert take.frame_count == 12 and take.fps == pytest.approx(60.0) and take.complete

    calibration = read_calibration(result.calibration_path)
    assert calibration.units == "mm" and calibration.ids == take.ids
    for ours, theirs in zip(rig.calibration, calibration, strict=True):
        for name in ("K", "dist", "R", "t"):
            assert getattr(theirs, name) == pytest.approx(getattr(ours, name), abs=1e-9)

    labels = read_labels(result.labels_path)
    assert labels.frame == 0 and set(labels.cameras) == set(take.ids)
    points = walk.positions(0)
    cameras = rig.cameras(walk, noise_sigma=2.0, seed=4)
    n_clicks = 0
    for camera, model in zip(cameras, calibration, strict=True):
        clicks = labels.cameras[model.id]
        assert len(clicks) > 0.6 * walk.n_markers  # most markers are clear in frame 0
        image = read_frame(take, model.id, 0)
        assert np.array_equal(image, camera.render(0))  # the same bytes as the camera
        truth = model.project(points)
        _, radii, _ = camera.project(0)
        for click in clicks:
            m = walk.names.index(click.name)
            assert (click.x, click.y) == pytest.approx(tuple(truth[m]), abs=1e-9)
            # and a marker is really drawn there (the window may catch a neighbour's edge)
            found = blob_centroid(image, click.x, click.y, radii[m] + 1.5)
            assert found == pytest.approx(truth[m], abs=0.1)
            n_clicks += 1
    assert n_clicks == result.n_labels

    truth = read_trc(result.ground_truth_path)
    assert truth.names == walk.names and truth.units == "mm"
    assert truth.xyz.shape == (12, 41, 3)
    assert truth.xyz == pytest.approx(walk.xyz[:12], abs=1e-3)


def test_labels_skip_merged_markers(walk: TrajectoryScene) -> None:
    rig = SyntheticRig.around(walk, 4)
    cameras = rig.cameras(walk, noise_sigma=0.0)
    labels = initial_labels(cameras, 0)
    for camera in cameras:
        centers, radii, visible = camera.project(0)
        clicked = {c.name for c in labels.cameras[camera.camera_id]}
        for m in np.nonzero(visible)[0]:
            others = [k for k in np.nonzero(visible)[0] if k != m]
            gap = np.linalg.norm(centers[others] - centers[m], axis=1) - radii[others] - radii[m]
            assert (walk.names[m] in clicked) == bool(gap.min() >= 2.0)
        hidden = set(walk.names) - {walk.names[m] for m in np.nonzero(visible)[0]}
        assert not clicked & hidden


def test_full_walk_four_cameras_in_a_few_seconds(walk: TrajectoryScene, tmp_path: Path) -> None:
    rig = SyntheticRig.around(walk, 4)
    start = time.perf_counter()
    result = render_take(walk, rig, tmp_path / "walk")
    elapsed = time.perf_counter() - start
    assert result.n_images == 151 * 4
    take = read_take(result.take_dir)
    assert take.frame_count == 151
    assert all(take.frame_path(c, 150) is not None for c in take.ids)
    assert elapsed < 15.0  # measured ~3 s on 2 shared cores


def test_overwrite_and_bad_arguments(tmp_path: Path) -> None:
    scene = WandScene(seed=1)
    rig = SyntheticRig.around(scene, 2)
    out = tmp_path / "wand"
    first = render_take(scene, rig, out, frames=3, noise_sigma=0.0)
    assert first.n_images == 6
    with pytest.raises(InputError, match="not empty"):
        render_take(scene, rig, out, frames=3)
    second = render_take(scene, rig, out, frames=2, overwrite=True)
    assert read_take(out).frame_count == 2 and second.n_images == 4
    assert not (out / "cam0" / "000002.png").exists()
    doc = json.loads((out / "labels.json").read_text())
    assert set(doc["cameras"]) == {"cam0", "cam1"}
    with pytest.raises(InputError, match="endless"):
        render_take(WalkingScene(), rig, tmp_path / "w")
    with pytest.raises(InputError, match="frames"):
        render_take(scene, rig, tmp_path / "x", frames=0)
    with pytest.raises(InputError, match="noise"):
        render_take(scene, rig, tmp_path / "y", frames=1, noise_sigma=-1.0)


def test_too_many_frames_of_a_recorded_scene(walk: TrajectoryScene, tmp_path: Path) -> None:
    rig = SyntheticRig.around(walk, 2)
    with pytest.raises(InputError, match="151"):
        render_take(walk, rig, tmp_path / "t", frames=152)
