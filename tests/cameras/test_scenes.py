"""Scenes: recorded trajectories placed Z up in mm, and the procedural scenes."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from openmocap_studio.cameras.scenes import (
    WALKING_MARKERS,
    LFrameScene,
    PendulumScene,
    TrajectoryScene,
    WalkingScene,
    WandScene,
    detect_up_axis,
    rotation_to_z_up,
    scene_from_name_or_file,
)
from openmocap_studio.errors import InputError
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.trajectory import MarkerTrajectories

WALK = "opensim_gait2354_subject01_walk1.trc"
RESOURCES = Path(__file__).resolve().parents[2] / "resources"


@pytest.fixture
def walk(data_dir: Path) -> TrajectoryScene:
    return TrajectoryScene.from_file(data_dir / WALK)


def per_frame_extent(xyz: np.ndarray) -> np.ndarray:
    """(F, M, 3) → (3,) median over frames of the extent across markers."""
    return np.nanmedian(np.nanmax(xyz, 1) - np.nanmin(xyz, 1), axis=0)


# ---------------------------------------------------------------- TrajectoryScene
def test_walk_trc_is_detected_y_up_and_stands_on_the_floor(walk: TrajectoryScene) -> None:
    assert walk.up_axis == "y"
    assert walk.names[0] == "R.ASIS" and walk.n_markers == 41
    assert walk.n_frames == 151 and walk.rate_hz == pytest.approx(60.0)
    extent = per_frame_extent(walk.xyz)
    assert 1650.0 < extent[2] < 1800.0  # a person's height, on z
    assert extent[0] < 800 and extent[1] < 800
    lo, hi = walk.bounds()
    assert lo[2] == pytest.approx(walk.marker_radius_mm)  # lowest marker on the floor
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx([0.0, 0.0], abs=1e-9)


def test_walk_trc_conversion_is_a_proper_rotation_of_the_file(
    walk: TrajectoryScene, data_dir: Path
) -> None:
    raw = read_trc(data_dir / WALK, zeros_as_missing=True).xyz
    # (x, y, z) file → (x, -z, y) + shift: pairwise distances and handedness kept
    expected = np.stack([raw[..., 0], -raw[..., 2], raw[..., 1]], axis=-1)
    shift = walk.xyz - expected
    assert np.nanstd(shift.reshape(-1, 3), axis=0) == pytest.approx([0, 0, 0], abs=1e-9)


@pytest.mark.parametrize(("axis", "sign"), [(0, 1), (1, 1), (2, 1), (0, -1), (1, -1), (2, -1)])
def test_up_axis_detection_on_any_axis(walk: TrajectoryScene, axis: int, sign: int) -> None:
    # Put the Z-up walk into a file frame whose up is sign * e_axis, then detect it.
    to_file = rotation_to_z_up(axis, sign).T
    data = walk.xyz @ to_file.T
    assert detect_up_axis(data) == (axis, sign)
    scene = TrajectoryScene(MarkerTrajectories(walk.names, data / 1000.0, 60.0, "m"))
    assert per_frame_extent(scene.xyz)[2] == pytest.approx(per_frame_extent(walk.xyz)[2])
    assert np.nanmin(scene.xyz[..., 2]) == pytest.approx(scene.marker_radius_mm)


@pytest.mark.parametrize(("axis", "sign"), [(0, 1), (1, 1), (2, 1), (0, -1), (1, -1), (2, -1)])
def test_rotation_to_z_up_is_proper(axis: int, sign: int) -> None:
    R = rotation_to_z_up(axis, sign)
    up = np.zeros(3)
    up[axis] = sign
    assert R @ up == pytest.approx([0, 0, 1])
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R @ R.T, np.eye(3))


def test_explicit_up_axis_centre_and_units(walk: TrajectoryScene) -> None:
    data = MarkerTrajectories(walk.names, walk.xyz / 1000.0, 60.0, "m")
    scene = TrajectoryScene(data, up_axis="z", centre=(500.0, -200.0, 100.0), marker_radius_mm=10)
    lo, hi = scene.bounds()
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx([500.0, -200.0])
    assert lo[2] == pytest.approx(110.0)
    assert hi - lo == pytest.approx(walk.bounds()[1] - walk.bounds()[0])
    assert scene.positions(3) == pytest.approx(walk.positions(3) + (lo - walk.bounds()[0]))


def test_trajectory_scene_rejects_bad_input(tmp_path: Path, walk: TrajectoryScene) -> None:
    with pytest.raises(InputError, match="unitless"):
        TrajectoryScene(MarkerTrajectories(walk.names, walk.xyz, 60.0, "unitless"))
    with pytest.raises(InputError, match="up_axis"):
        TrajectoryScene(MarkerTrajectories(walk.names, walk.xyz, 60.0), up_axis="w")
    nan = np.full((3, 2, 3), np.nan)
    with pytest.raises(InputError, match="missing"):
        TrajectoryScene(MarkerTrajectories(["a", "b"], nan, 60.0))
    bad = tmp_path / "walk.xyz"
    bad.write_text("1 2 3\n")
    with pytest.raises(InputError, match="unknown trajectory file type"):
        TrajectoryScene.from_file(bad)
    with pytest.raises(IndexError):
        walk.positions(151)


def test_interpolation_between_frames(walk: TrajectoryScene) -> None:
    mid = walk.positions_at(2.5 / walk.rate_hz)
    assert mid == pytest.approx(0.5 * (walk.positions(2) + walk.positions(3)))
    assert walk.positions_at(100.0) == pytest.approx(walk.positions(150))


def test_hull_points_contain_every_marker(walk: TrajectoryScene) -> None:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(walk.hull_points())
    points = walk.xyz.reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    inside = points @ hull.equations[:, :3].T + hull.equations[:, 3]
    assert inside.max() < 1e-6  # every marker on the inner side of every face


# ------------------------------------------------------------------ procedural
def sample(scene, seconds: float = 30.0, step: int = 5) -> np.ndarray:
    return np.stack([scene.positions(i) for i in range(0, int(seconds * scene.rate_hz), step)])


def test_wand_keeps_its_spacing_and_stays_in_its_volume() -> None:
    wand = WandScene(seed=3)
    assert wand.names == ["wand0", "wand1", "wand2"] and wand.n_frames is None
    p = sample(wand, 120.0)
    d01 = np.linalg.norm(p[:, 1] - p[:, 0], axis=1)
    d02 = np.linalg.norm(p[:, 2] - p[:, 0], axis=1)
    assert d01 == pytest.approx(150.0) and d02 == pytest.approx(500.0)
    lo, hi = wand.bounds()
    assert np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9)
    # covers the volume: the midpoint reaches most of every axis' range
    mid = p.mean(axis=1)
    reach = (mid.max(0) - mid.min(0)) / (hi - lo - 500.0)
    assert np.all(reach > 0.6)
    # turns through every direction, including steep ones
    direction = (p[:, 2] - p[:, 0]) / 500.0
    assert np.abs(direction[:, 2]).max() > 0.7
    assert np.ptp(np.arctan2(direction[:, 1], direction[:, 0])) > 5.0


def test_wand_is_smooth_and_deterministic_by_seed() -> None:
    a, b, c = WandScene(seed=1), WandScene(seed=1), WandScene(seed=2)
    assert np.array_equal(a.positions(1234), b.positions(1234))
    assert not np.allclose(a.positions(1234), c.positions(1234))
    p = np.stack([a.positions(i) for i in range(3000)])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=2) * a.rate_hz  # mm/s
    assert speed.max() < 4000.0  # a hand's speed, no jumps
    assert speed.mean() > 200.0  # and it moves


def test_two_marker_wand_and_bad_spacing() -> None:
    wand = WandScene((0.0, 500.0))
    p = wand.positions(77)
    assert wand.names == ["wand0", "wand1"]
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(500.0)
    with pytest.raises(InputError):
        WandScene((0.0, 500.0, 150.0))
    with pytest.raises(InputError):
        WandScene(volume_mm=(400.0, 1000.0, 1000.0))


def test_lframe_default_and_moved() -> None:
    lframe = LFrameScene()
    assert lframe.positions(0) == pytest.approx(np.array([[0, 0, 0], [400, 0, 0], [0, 200, 0]]))
    assert np.array_equal(lframe.positions(0), lframe.positions(500))
    moved = LFrameScene(offset_mm=(100, 50, 0), rotation_deg=90.0, floor_offset_mm=12.0)
    assert moved.positions(0) == pytest.approx(
        np.array([[100, 50, 12], [100, 450, 12], [-100, 50, 12]])
    )


def test_pendulum_swings_with_the_ideal_period() -> None:
    pendulum = PendulumScene(3, length_mm=1000.0, spacing_mm=200.0)
    period = 2.0 * math.pi * math.sqrt(1000.0 / 9810.0)
    t = np.linspace(0.0, 3.0 * period, 400)
    p = np.stack([pendulum.positions_at(x) for x in t])
    arm = np.linalg.norm(p - pendulum.pivot, axis=2)
    assert arm == pytest.approx(np.broadcast_to([1000.0, 800.0, 600.0], arm.shape))
    assert pendulum.positions_at(1.3) == pytest.approx(pendulum.positions_at(1.3 + period))
    lo, hi = pendulum.bounds()
    assert np.all(p >= lo - 1e-6) and np.all(p <= hi + 1e-6)
    assert np.ptp(p[:, 0, 0]) == pytest.approx(2000.0 * math.sin(math.radians(30.0)), rel=1e-3)


def test_walking_markers_are_the_default_skeleton_joints() -> None:
    text = (RESOURCES / "default_skeleton.bvh").read_text()
    joints = re.findall(r"^\s*(?:ROOT|JOINT)\s+(\S+)", text, flags=re.MULTILINE)
    assert list(WALKING_MARKERS) == joints
    assert WalkingScene().names == joints


def test_walking_figure_is_human_and_walks_the_circle() -> None:
    walker = WalkingScene(radius_mm=1500.0)
    assert walker.n_frames is None and walker.rate_hz == 100.0
    p = sample(walker, 12.0, 2)  # one lap at 1.1 m/s is 8.6 s
    names = walker.names
    head, foot = (
        p[:, names.index("Head")],
        p[:, [names.index("LeftFoot"), names.index("RightFoot")]],
    )
    assert head[:, 2].min() > 1650.0 and head[:, 2].max() < 1800.0
    lowest_foot = foot[..., 2].min(axis=1)
    assert np.ptp(lowest_foot) < 1.0 and 50.0 < lowest_foot[0] < 120.0  # a foot is down
    assert np.ptp(foot[:, 0, 2]) > 60.0  # and each foot lifts in swing
    hips = p[:, names.index("Hips"), :2]
    assert np.linalg.norm(hips, axis=1) == pytest.approx(1500.0, abs=150.0)
    heading = np.unwrap(np.arctan2(hips[:, 1], hips[:, 0]))
    assert heading[-1] - heading[0] > 2.0 * math.pi  # a full lap
    # the arms swing opposite to the legs
    left_hand_x = p[:, names.index("LeftHand")] - p[:, names.index("Hips")]
    assert np.ptp(np.linalg.norm(left_hand_x[:, :2], axis=1)) > 100.0
    # separated markers, inside the framing hull
    assert min(pdist(frame).min() for frame in p) > 100.0
    radial = np.linalg.norm(p[..., :2], axis=2)
    hull_r = np.linalg.norm(walker.hull_points()[:, :2], axis=1).min()
    assert radial.max() < hull_r and p[..., 2].max() < walker.hull_points()[:, 2].max()


def test_scene_from_name_or_file(data_dir: Path) -> None:
    assert isinstance(scene_from_name_or_file("walking"), WalkingScene)
    wand = scene_from_name_or_file("Wand", rate_hz=50.0, seed=4)
    assert isinstance(wand, WandScene) and wand.rate_hz == 50.0
    assert np.array_equal(wand.positions(10), WandScene(seed=4, rate_hz=50.0).positions(10))
    assert isinstance(scene_from_name_or_file("lframe"), LFrameScene)
    assert isinstance(scene_from_name_or_file("pendulum"), PendulumScene)
    assert scene_from_name_or_file(data_dir / WALK).n_frames == 151
    with pytest.raises(InputError, match="built-in"):
        scene_from_name_or_file("nonexistent.trc")


def test_trajectories_of_a_scene() -> None:
    walker = WalkingScene()
    traj = walker.trajectories(25)
    assert traj.xyz.shape == (25, 18, 3) and traj.units == "mm"
    assert traj.xyz[24] == pytest.approx(walker.positions(24))
    with pytest.raises(InputError):
        walker.trajectories()
