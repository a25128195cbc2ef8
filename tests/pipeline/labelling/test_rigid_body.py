"""Rigid-body poses: the Kabsch fit, outlier rejection, the no-lag filter, the solver."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from openmocap_studio.errors import InputError
from openmocap_studio.model.marker_set import Segment, marker_set_from_positions
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.rigid_body import (
    BodyPose,
    RigidBodyParams,
    RigidBodySolver,
    RigidBodyTracker,
    kabsch,
    matrix_from_quaternion,
    off_line_rms,
    quaternion_from_matrix,
    rotation_angle_deg,
    rotation_from_vector,
    rotation_vector,
    solve_pose,
)

#: A 5-marker body (mm, body frame), not planar, no symmetry.
BODY = np.array(
    [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 80.0, 0.0], [30.0, 40.0, 60.0], [-50.0, 20.0, 30.0]]
)
NAMES = ("d1_a", "d1_b", "d1_c", "d1_d", "d1_e")
RATE = 100.0


def _marker_set(extra_names: tuple[str, ...] = ()) -> object:
    names = (*extra_names, *NAMES)
    positions = np.vstack([np.zeros((len(extra_names), 3)), BODY])
    return marker_set_from_positions(names, positions, [Segment("drone1", NAMES, rigid=True)])


def _rec(index: int, world: np.ndarray, names: tuple[str, ...] = NAMES) -> Reconstruction:
    return Reconstruction(index, index / RATE, names, world, np.zeros(len(names)))


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    return Rotation.random(random_state=rng).as_matrix()


def _world(r: np.ndarray, t: np.ndarray, body: np.ndarray = BODY) -> np.ndarray:
    return body @ r.T + t


# -------------------------------------------------------------------- rotations
def test_rotation_helpers_match_scipy() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        rot = Rotation.random(random_state=rng)
        m = rot.as_matrix()
        x, y, z, w = rot.as_quat()
        q = quaternion_from_matrix(m)
        expected = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, expected, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quaternion(q), m, atol=1e-12)
        np.testing.assert_allclose(rotation_vector(m), rot.as_rotvec(), atol=1e-10)
        np.testing.assert_allclose(rotation_from_vector(rot.as_rotvec()), m, atol=1e-12)
    # Tiny and zero angles stay exact (no 0/0).
    np.testing.assert_allclose(rotation_vector(rotation_from_vector([1e-9, 0, 0])), [1e-9, 0, 0])
    np.testing.assert_array_equal(rotation_from_vector(np.zeros(3)), np.eye(3))
    assert rotation_angle_deg(np.eye(3), rotation_from_vector([0, 0, math.radians(30)])) == (
        pytest.approx(30.0, abs=1e-9)
    )


# ---------------------------------------------------------------------- kabsch
def test_kabsch_recovers_an_exact_pose() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        r_true = _random_rotation(rng)
        t_true = rng.uniform(-3000, 3000, 3)
        r, t, rms = kabsch(BODY, _world(r_true, t_true))
        assert np.abs(t - t_true).max() < 1e-9
        assert np.abs(r - r_true).max() < 1e-9
        assert rms < 1e-9


def test_kabsch_never_returns_a_reflection() -> None:
    rng = np.random.default_rng(2)
    mirror = np.diag([1.0, 1.0, -1.0])
    for body in (BODY, BODY[:3], BODY[:4]):  # 3 markers: planar, the easy case to get wrong
        for _ in range(20):
            # The world points are a mirror image of the body: the best *orthogonal*
            # map is a reflection; a rigid body can only be rotated.
            world = body @ mirror.T @ _random_rotation(rng).T + rng.uniform(-500, 500, 3)
            r, _, _ = kabsch(body, world)
            assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
            np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_weighted_kabsch_ignores_a_zero_weight_marker() -> None:
    r_true = rotation_from_vector([0.3, -0.2, 1.0])
    world = _world(r_true, np.array([10.0, 20.0, 30.0]))
    world[4] += [40.0, 0.0, 0.0]
    r, _t, rms = kabsch(BODY, world, weights=np.array([1.0, 2.0, 1.0, 0.5, 0.0]))
    assert np.abs(r - r_true).max() < 1e-9 and rms < 1e-9
    with pytest.raises(ValueError, match="weights"):
        kabsch(BODY, world, weights=np.zeros(5))


# ------------------------------------------------------------------ solve_pose
def test_solve_pose_exact() -> None:
    r_true = rotation_from_vector([0.4, 2.0, -1.1])
    t_true = np.array([-412.31, 220.05, 1034.77])
    pose = solve_pose(BODY, _world(r_true, t_true), body="drone1", index=7, time_s=0.07)
    assert pose is not None
    assert np.abs(pose.position_mm - t_true).max() < 1e-9
    assert np.abs(pose.rotation - r_true).max() < 1e-9
    assert pose.quaternion[0] >= 0 and np.linalg.norm(pose.quaternion) == pytest.approx(1.0)
    assert (pose.body, pose.index, pose.time_s, pose.markers) == ("drone1", 7, 0.07, 5)
    assert pose.residual_mm < 1e-9 and pose.kept.all()
    np.testing.assert_allclose(pose.transform(BODY), _world(r_true, t_true), atol=1e-9)


def test_a_displaced_marker_is_rejected_and_does_not_tilt_the_body() -> None:
    rng = np.random.default_rng(3)
    for bad in range(5):
        r_true = _random_rotation(rng)
        t_true = rng.uniform(-1000, 1000, 3)
        world = _world(r_true, t_true) + rng.normal(0, 0.3, BODY.shape)
        direction = rng.normal(size=3)
        world[bad] += 50.0 * direction / np.linalg.norm(direction)  # a ghost or a mislabel
        pose = solve_pose(BODY, world)
        assert pose is not None
        assert pose.markers == 4 and not pose.kept[bad] and pose.kept.sum() == 4
        # Exactly the fit of the four good markers, as if the ghost was not there...
        good = np.arange(5) != bad
        r_good, t_good, rms_good = kabsch(BODY[good], world[good])
        assert np.abs(pose.position_mm - t_good).max() < 1e-9
        assert np.abs(pose.rotation - r_good).max() < 1e-9
        assert pose.residual_mm == pytest.approx(rms_good, abs=1e-12)
        # ...so within the noise of σ 0.3 mm on four markers 60-155 mm apart.
        assert np.linalg.norm(pose.position_mm - t_true) < 1.0
        assert rotation_angle_deg(pose.rotation, r_true) < 1.0
        # Unrejected, the ghost would have tilted it by degrees.
        r_all, _, _ = kabsch(BODY, world)
        assert rotation_angle_deg(r_all, r_true) > 3.0


def test_too_few_or_collinear_markers_give_no_pose() -> None:
    r_true = rotation_from_vector([0.1, 0.2, 0.3])
    world = _world(r_true, np.array([0.0, 0.0, 1000.0]))
    two = world.copy()
    two[2:] = np.nan
    assert solve_pose(BODY, two) is None
    line = np.outer(np.array([0.0, 40.0, 100.0, 170.0]), [1.0, 0.5, 0.2])
    assert off_line_rms(line) < 1e-9
    assert solve_pose(line, _world(r_true, np.zeros(3), line)) is None
    # Five markers, but the three seen are collinear (0, 1 and a point between).
    body = BODY.copy()
    body[3] = [50.0, 0.0, 0.0]
    seen = _world(r_true, np.zeros(3), body)
    seen[[2, 4]] = np.nan
    assert solve_pose(body, seen) is None
    # Three seen markers of a triangle are enough.
    three = world.copy()
    three[3:] = np.nan
    pose = solve_pose(BODY, three)
    assert pose is not None and pose.markers == 3


def test_a_fit_that_stays_bad_is_no_pose() -> None:
    world = _world(np.eye(3), np.zeros(3), BODY[:3])
    world[2] += [0.0, 30.0, 0.0]  # a 3-marker body cannot drop its bad marker
    assert solve_pose(BODY[:3], world, max_rms_mm=5.0) is None
    assert solve_pose(BODY[:3], world, max_rms_mm=50.0) is not None


def test_quaternion_is_continuous_through_a_full_turn() -> None:
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    angles = np.radians(np.arange(0.0, 721.0, 5.0))
    # solve_pose with the previous quaternion as the reference, and the solver.
    solver = RigidBodySolver(_marker_set())
    ref = None
    from_solve, from_solver = [], []
    for i, angle in enumerate(angles):
        world = _world(rotation_from_vector(axis * angle), np.array([0.0, 0.0, 1000.0]))
        pose = solve_pose(BODY, world, reference_quaternion=ref)
        assert pose is not None
        ref = pose.quaternion
        from_solve.append(pose.quaternion)
        (tracked,) = solver.solve(_rec(i, world))
        assert tracked is not None
        from_solver.append(tracked.quaternion)
    for qs in (np.array(from_solve), np.array(from_solver)):
        steps = np.einsum("ij,ij->i", qs[1:], qs[:-1])
        assert steps.min() > math.cos(math.radians(5.0) / 2) - 1e-9  # no sign flip
        np.testing.assert_allclose(qs[72], -qs[0], atol=1e-9)  # 360°: -q, the same rotation
        np.testing.assert_allclose(qs[144], qs[0], atol=1e-9)  # 720°: back to q
    # Without a reference w >= 0 (the first pose of a track).
    world = _world(rotation_from_vector(axis * math.radians(300)), np.zeros(3))
    pose = solve_pose(BODY, world)
    assert pose is not None and pose.quaternion[0] >= 0


# ------------------------------------------------------------------- filtering
Motion = Callable[[float], tuple[np.ndarray, np.ndarray]]


def _run(
    motion: Motion, frames: int, sigma: float, seed: int, solver: RigidBodySolver | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Filtered and raw errors per frame: position ``(F, 3)`` mm (estimate − truth)
    and rotation ``(F, 3)`` rad (world-frame rotation vector truth → estimate)."""
    rng = np.random.default_rng(seed)
    solver = RigidBodySolver(_marker_set()) if solver is None else solver
    out = np.zeros((4, frames, 3))
    for i in range(frames):
        r_true, t_true = motion(i / RATE)
        world = _world(r_true, t_true) + rng.normal(0, sigma, BODY.shape)
        (pose,) = solver.solve(_rec(i, world))
        raw = solve_pose(BODY, world)
        assert pose is not None and raw is not None
        out[0, i] = pose.position_mm - t_true
        out[1, i] = rotation_vector(pose.rotation @ r_true.T)
        out[2, i] = raw.position_mm - t_true
        out[3, i] = rotation_vector(raw.rotation @ r_true.T)
    return out[0], out[1], out[2], out[3]


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def test_filter_has_no_lag_at_constant_velocity_and_angular_rate() -> None:
    velocity = np.array([1500.0, 400.0, -300.0])  # mm/s
    axis = np.array([0.2, -0.4, 0.9]) / np.linalg.norm([0.2, -0.4, 0.9])
    rate = math.radians(360.0)  # rad/s
    start = rotation_from_vector([0.5, 0.1, -0.3])

    def motion(t: float) -> tuple[np.ndarray, np.ndarray]:
        origin = np.array([0.0, 0.0, 1000.0])
        return rotation_from_vector(axis * rate * t) @ start, origin + velocity * t

    pos, rot, raw_pos, raw_rot = _run(motion, 1500, sigma=0.3, seed=5)
    pos, rot, raw_pos, raw_rot = pos[20:], rot[20:], raw_pos[20:], raw_rot[20:]
    # No lag: the mean error is ~0 (a filter a tenth of a frame behind would be
    # 1.5 mm and 0.36° off), and what is left is the noise's own mean: the raw
    # fits' mean error, to a few µm and thousandths of a degree.
    assert np.abs(pos.mean(axis=0)).max() < 0.02  # mm
    assert np.degrees(np.abs(rot.mean(axis=0))).max() < 0.02
    assert np.abs(pos.mean(axis=0) - raw_pos.mean(axis=0)).max() < 0.001
    assert np.degrees(np.abs(rot.mean(axis=0) - raw_rot.mean(axis=0))).max() < 0.001
    # And less noise than the raw per-frame fits.
    assert _rms(pos) < 0.85 * _rms(raw_pos)
    assert _rms(rot) < 0.85 * _rms(raw_rot)


def test_filter_follows_a_body_flying_and_turning_fast() -> None:
    # 2 m/s round a 300 mm circle (13 m/s² inwards) bobbing 200 mm up and down,
    # spinning at 720°/s about an axis that wobbles: a fast drone or a swung prop.
    radius, speed, spin = 300.0, 2000.0, math.radians(720.0)

    def motion(t: float) -> tuple[np.ndarray, np.ndarray]:
        w = speed / radius
        position = np.array(
            [radius * math.cos(w * t), radius * math.sin(w * t), 1000 + 200 * math.sin(3 * t)]
        )
        tilt = rotation_from_vector([0.3 * math.sin(2 * t), 0.2 * t, 0.0])
        return tilt @ rotation_from_vector([0.0, 0.0, spin * t]), position

    pos, rot, _raw_pos, raw_rot = _run(motion, 300, sigma=0.3, seed=6)
    rot_deg = np.degrees(np.linalg.norm(rot, axis=1))
    assert _rms(pos) <= 1.0  # mm, every frame from the first
    assert float(np.sqrt(np.mean(rot_deg**2))) <= 0.5  # degrees
    assert _rms(rot) < _rms(raw_rot)  # the rotation is still smoothed at 720°/s


def test_filter_is_exact_at_constant_acceleration_from_the_first_frame() -> None:
    axis = np.array([0.6, 0.0, 0.8])

    def motion(t: float) -> tuple[np.ndarray, np.ndarray]:
        # 5 m/s² and 20 rad/s² from 0.5 m/s and 3 rad/s: quadratic in time.
        position = np.array([500.0 * t + 2500.0 * t * t, -200.0 * t, 1000.0 - 1000.0 * t * t])
        angle = 3.0 * t + 10.0 * t * t
        return rotation_from_vector(axis * angle), position

    pos, rot, _, _ = _run(motion, 200, sigma=0.0, seed=0)
    # The track's start (least-squares gains) and its steady state are both exact
    # on a quadratic: no transient, no lag.
    assert np.abs(pos).max() < 1e-6
    assert np.abs(rot).max() < 1e-9


def test_filter_follows_a_sudden_stop() -> None:
    def motion(t: float) -> tuple[np.ndarray, np.ndarray]:
        stop = 0.5
        x = 2000.0 * min(t, stop)
        return np.eye(3), np.array([x, 0.0, 1000.0])

    pos, _, _, _ = _run(motion, 100, sigma=0.0, seed=0)
    # Frames 51..: stopped; a constant-acceleration filter alone would overshoot by
    # tens of mm; the restart on the jump puts it back on the measurement.
    assert np.abs(pos[51:]).max() < 1e-6


def test_track_carried_across_a_short_gap_restarted_after_a_long_one() -> None:
    axis = np.array([0.0, 0.0, 1.0])
    rate = math.radians(360.0)
    velocity = np.array([800.0, 0.0, 0.0])

    def world_at(i: int) -> np.ndarray:
        t = i / RATE
        return _world(rotation_from_vector(axis * rate * t), velocity * t)

    for hidden, new_track in ((range(60, 66), False), (range(60, 80), True)):
        solver = RigidBodySolver(_marker_set(), max_gap_frames=10)
        poses: list[BodyPose | None] = []
        for i in range(100):
            world = world_at(i)
            if i in hidden:
                world[:] = np.nan
            poses.append(solver.solve(_rec(i, world))[0])
        assert all(poses[i] is None for i in hidden)
        back = poses[hidden.stop]
        assert back is not None
        # Turned past 180° by then (w < 0 on the continuous curve): a carried track
        # keeps the sign, a new one starts with w >= 0.
        assert (back.quaternion[0] >= 0) == new_track
        angle = rate * hidden.stop / RATE
        expected = quaternion_from_matrix(rotation_from_vector(axis * angle))
        np.testing.assert_allclose(np.abs(back.quaternion @ expected), 1.0, atol=1e-9)
        np.testing.assert_allclose(back.position_mm, velocity * hidden.stop / RATE, atol=1e-6)


def test_alpha_one_is_the_raw_fit() -> None:
    rng = np.random.default_rng(8)
    solver = RigidBodySolver(_marker_set(), position_alpha=1.0, rotation_alpha=1.0)
    for i in range(50):
        world = _world(rotation_from_vector([0, 0, 0.1 * i]), np.array([10.0 * i, 0, 0]))
        world += rng.normal(0, 0.3, world.shape)
        (pose,) = solver.solve(_rec(i, world))
        raw = solve_pose(BODY, world)
        assert pose is not None and raw is not None
        np.testing.assert_allclose(pose.position_mm, raw.position_mm, atol=1e-12)
        np.testing.assert_allclose(np.abs(pose.quaternion @ raw.quaternion), 1.0, atol=1e-12)


# ---------------------------------------------------------------------- solver
def test_solver_reads_the_bodies_markers_by_name() -> None:
    extra = ("LASI", "RASI")
    marker_set = _marker_set(extra)
    second = Segment("wand", ("LASI", "RASI"), rigid=False)  # not rigid: not solved
    marker_set = marker_set_from_positions(
        marker_set.names, marker_set.positions, [*marker_set.segments, second]
    )
    solver = RigidBodySolver(marker_set)
    assert solver.body_names == ("drone1",)
    r_true = rotation_from_vector([0.2, 0.1, 0.0])
    world = _world(r_true, np.array([1.0, 2.0, 3.0]))
    # The reconstruction names the markers in another order, with others, and
    # not d1_e (never reconstructed this session).
    names = ("RASI", "d1_c", "d1_a", "LASI", "d1_d", "d1_b")
    xyz = np.array([[9.0, 9, 9], world[2], world[0], [8.0, 8, 8], world[3], world[1]])
    (pose,) = solver.solve(Reconstruction(3, 0.03, names, xyz, np.zeros(6)))
    assert pose is not None and pose.markers == 4
    np.testing.assert_array_equal(pose.kept, [True, True, True, True, False])
    assert np.abs(pose.position_mm - [1.0, 2.0, 3.0]).max() < 1e-9
    assert (pose.index, pose.time_s, pose.body) == (3, 0.03, "drone1")
    assert solver.solve(_rec(4, np.full((5, 3), np.nan))) == [None]


def test_solver_in_metres_gives_poses_in_mm() -> None:
    r_true = rotation_from_vector([0.0, 0.5, 0.0])
    world_mm = _world(r_true, np.array([-412.31, 220.05, 1034.77]))
    solver = RigidBodySolver(_marker_set(), units="m")
    (pose,) = solver.solve(_rec(0, world_mm / 1000.0))
    assert pose is not None
    np.testing.assert_allclose(pose.position_mm, [-412.31, 220.05, 1034.77], atol=1e-9)
    with pytest.raises(InputError, match="unitless"):
        RigidBodySolver(_marker_set(), units="unitless")


def test_params_are_validated_and_changed_live() -> None:
    with pytest.raises(InputError, match="position_alpha"):
        RigidBodyParams(position_alpha=0.0)
    with pytest.raises(InputError, match="max_gap_frames"):
        RigidBodyParams(max_gap_frames=-1)
    with pytest.raises(InputError, match="outlier_mm"):
        RigidBodyParams(outlier_mm=float("nan"))
    solver = RigidBodySolver(_marker_set(), outlier_mm=8.0)
    assert solver.params.outlier_mm == 8.0
    solver.update_params(rotation_alpha=0.9)
    assert all(t.params.rotation_alpha == 0.9 for t in solver.trackers)
    tracker = RigidBodyTracker()
    assert tracker.update(None) is None


def test_a_rigid_body_marker_without_position_is_refused() -> None:
    positions = BODY.copy()
    positions[2] = np.nan
    marker_set = marker_set_from_positions(NAMES, positions, [Segment("drone1", NAMES, True)])
    with pytest.raises(InputError, match="d1_c"):
        RigidBodySolver(marker_set)
