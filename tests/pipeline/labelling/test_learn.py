"""Learning a marker set from labelled trajectories: segments, statistics, reference pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from openmocap_studio.io.markerset_file import read_marker_set, write_marker_set
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling.learn import frames_used, learn_marker_set

FRAMES = 80
# Two rigid clusters (mm, in their own frames) and a marker that wanders alone.
ARM = np.array([[0.0, 0.0, 0.0], [150.0, 0.0, 0.0], [0.0, 90.0, 0.0], [40.0, 30.0, 70.0]])
HEAD = np.array([[0.0, 0.0, 0.0], [0.0, 110.0, 0.0], [80.0, 0.0, 50.0]])


def _two_clusters(seed: int = 0) -> MarkerTrajectories:
    """ARM spins and slides, HEAD rotates the other way elsewhere, LOOSE drifts."""
    rng = np.random.default_rng(seed)
    t = np.arange(FRAMES) / 50.0
    xyz = np.empty((FRAMES, 8, 3))
    for f, s in enumerate(t):
        arm_rot = Rotation.from_rotvec([0.0, 0.0, 2.0 * s]).as_matrix()
        head_rot = Rotation.from_rotvec([1.5 * s, 0.3, 0.0]).as_matrix()
        xyz[f, :4] = ARM @ arm_rot.T + [100.0 * s, 0.0, 1000.0]
        xyz[f, 4:7] = HEAD @ head_rot.T + [600.0, 300.0 * np.sin(3 * s), 1500.0]
        xyz[f, 7] = [-400.0, 0.0, 800.0] + 200.0 * rng.standard_normal(3)
    names = ["a0", "a1", "a2", "a3", "h0", "h1", "h2", "loose"]
    return MarkerTrajectories(names, xyz, rate_hz=50.0)


def test_two_rigid_clusters_become_two_segments() -> None:
    ms = learn_marker_set(_two_clusters())
    assert [s.name for s in ms.segments] == ["segment1", "segment2"]
    assert [s.markers for s in ms.segments] == [("a0", "a1", "a2", "a3"), ("h0", "h1", "h2")]
    assert not any(s.rigid for s in ms.segments)
    stats = {(s.a, s.b): s for s in ms.distances}
    assert len(stats) == 8 * 7 // 2  # every pair seen in every frame
    a01 = stats[("a0", "a1")]
    assert a01.mean == pytest.approx(150.0) and a01.std < 1e-9
    assert a01.min == pytest.approx(150.0) and a01.max == pytest.approx(150.0)
    assert stats[("a0", "h0")].std > 20.0 and stats[("h2", "loose")].std > 50.0
    # The reference pose is one frame's shape, centred: the arm's own distances.
    arm = ms.positions[:4]
    np.testing.assert_allclose(
        np.linalg.norm(arm[:, None] - arm[None], axis=-1),
        np.linalg.norm(ARM[:, None] - ARM[None], axis=-1),
        atol=1e-9,
    )
    np.testing.assert_allclose(ms.positions.mean(axis=0), 0.0, atol=1e-9)
    assert ms.units == "mm" and ms.extra["learned"]["frames_used"] == FRAMES


def test_skin_noise_within_the_threshold_still_groups() -> None:
    traj = _two_clusters()
    rng = np.random.default_rng(1)
    traj.xyz[:, :7] += rng.normal(0.0, 1.0, (FRAMES, 7, 3))  # ~1.4 mm distance std
    ms = learn_marker_set(traj, segment_std_mm=5.0)
    assert [s.markers for s in ms.segments] == [("a0", "a1", "a2", "a3"), ("h0", "h1", "h2")]
    assert ms.segments == learn_marker_set(traj, segment_std_mm=8.0).segments
    # A threshold under the noise splits everything.
    assert learn_marker_set(traj, segment_std_mm=0.1).segments == ()


def test_missing_data() -> None:
    traj = _two_clusters()
    truth = traj.xyz.copy()
    # a1 missing in the first half, h2 seen only in 5 frames, h1 missing with a
    # coordinate only (the whole marker counts as missing).
    traj.xyz[: FRAMES // 2, 1] = np.nan
    traj.xyz[5:, 6] = np.nan
    traj.xyz[10, 5, 2] = np.nan
    traj.xyz[:10, 7] = np.nan  # so that a later frame has the most markers
    ms = learn_marker_set(traj, min_frames=10)
    pairs = {frozenset((s.a, s.b)) for s in ms.distances}
    assert frozenset(("a0", "a1")) in pairs
    assert not any("h2" in p for p in pairs)  # seen together in < 10 frames
    stats = {(s.a, s.b): s for s in ms.distances}
    assert stats[("a0", "a1")].mean == pytest.approx(150.0)
    assert stats[("h0", "h1")].mean == pytest.approx(110.0)
    # h2 has no statistics, so it joins no segment.
    assert [s.markers for s in ms.segments] == [("a0", "a1", "a2", "a3"), ("h0", "h1")]
    # The reference frame has the most markers (a later one, with a1 and loose); h2 is
    # missing there, and with no segment it cannot be carried over: NaN.
    ref = ms.extra["learned"]["reference_row"]
    assert ref >= FRAMES // 2
    assert np.isnan(ms.positions[6]).all() and np.isfinite(np.delete(ms.positions, 6, 0)).all()
    np.testing.assert_allclose(ms.positions[1] - ms.positions[0], truth[ref, 1] - truth[ref, 0])


def test_marker_missing_in_the_reference_frame_is_carried_over() -> None:
    traj = _two_clusters()
    truth = traj.xyz.copy()
    traj.xyz[30:, 3] = np.nan  # a3 seen only early; a0..a2 carry it into the reference
    traj.xyz[:30, 6:] = np.nan  # so that a later frame has the most markers
    ms = learn_marker_set(traj)
    ref = ms.extra["learned"]["reference_row"]
    assert ref >= 30 and ms.segments[0].markers == ("a0", "a1", "a2", "a3")
    np.testing.assert_allclose(ms.positions[3] - ms.positions[0], truth[ref, 3] - truth[ref, 0])


def test_nothing_to_learn() -> None:
    empty = MarkerTrajectories(["a", "b"], np.full((4, 2, 3), np.nan), rate_hz=10.0)
    ms = learn_marker_set(empty)
    assert ms.names == ("a", "b") and ms.segments == () and ms.distances == ()
    assert np.isnan(ms.positions).all() and frames_used(empty) == 0
    one = MarkerTrajectories(["a"], np.zeros((3, 1, 3)), rate_hz=10.0)
    assert learn_marker_set(one).segments == ()


def test_metres_and_file_round_trip(tmp_path: Path) -> None:
    traj = _two_clusters()
    metres = MarkerTrajectories(traj.names, traj.xyz / 1000.0, rate_hz=50.0, units="m")
    ms = learn_marker_set(metres)  # 5 mm is 0.005 m
    assert ms.units == "m" and len(ms.segments) == 2
    write_marker_set(ms, tmp_path / "set.json")
    back = read_marker_set(tmp_path / "set.json")
    assert back.segments == ms.segments and len(back.distances) == len(ms.distances)
    assert dict(back.extra) == dict(ms.extra)


def test_opensim_walk(shared_data: Path) -> None:
    path = shared_data / "trajectories" / "opensim_gait2354_subject01_walk1.trc"
    if not path.is_file():
        pytest.skip(f"{path} is not there")
    ms = learn_marker_set(read_trc(path))
    by_marker = {m: s.name for s in ms.segments for m in s.markers}
    for side in "RL":
        for bone in ("Thigh", "Shank"):
            members = {by_marker.get(f"{side}.{bone}.{k}") for k in ("Upper", "Front", "Rear")}
            assert len(members) == 1 and None not in members, (side, bone, members)
        # The bones of a leg are told apart across its joints.
        assert by_marker[f"{side}.Thigh.Upper"] != by_marker[f"{side}.Shank.Upper"]
        assert by_marker[f"{side}.Shank.Upper"] != by_marker.get(f"{side}.Heel")
        assert by_marker[f"{side}.Heel"] == by_marker[f"{side}.Midfoot.Lat"]
        assert by_marker[f"{side}.Toe.Lat"] == by_marker[f"{side}.Toe.Med"]
    assert {by_marker[m] for m in ("R.ASIS", "L.ASIS", "V.Sacral")} == {by_marker["R.ASIS"]}
    legs = ("Thigh", "Shank", "Heel", "Midfoot", "Toe")
    for s in ms.segments:
        sides = {m[0] for m in s.markers if any(part in m for part in legs)}
        assert len(sides) <= 1, f"{s.name} merges left and right legs: {s.markers}"
    assert np.isfinite(ms.positions).all() and len(ms.distances) == 41 * 40 // 2
