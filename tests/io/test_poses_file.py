"""Poses CSV (file-formats.md §8): exact content, a body not found, round trip, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.poses_file import HEADER, PosesWriter, read_poses
from openmocap_studio.model.marker_set import MarkerSet, Segment, marker_set_from_positions
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.rigid_body import (
    BodyPose,
    RigidBodySolver,
    rotation_from_vector,
)

D1 = ("d1_a", "d1_b", "d1_c", "d1_d")
WAND = ("w_a", "w_b", "w_c")
NAMES = ("LASI", *D1, *WAND)
POSITIONS = np.array(
    [
        [0.0, 0.0, 0.0],  # LASI: not a rigid body's
        [0.0, 0.0, 0.0],
        [100.0, 0.0, 0.0],
        [0.0, 80.0, 0.0],
        [30.0, 40.0, 60.0],
        [0.0, 0.0, 0.0],
        [150.0, 0.0, 0.0],
        [500.0, 30.0, 0.0],
    ]
)


def _marker_set() -> MarkerSet:
    return marker_set_from_positions(
        NAMES,
        POSITIONS,
        [
            Segment("pelvis", ("LASI", "d1_a"), rigid=False),
            Segment("drone1", D1, rigid=True),
            Segment("wand, long", WAND, rigid=True),  # a comma: quoted
        ],
    )


def _rec(index: int, xyz: np.ndarray, time_s: float | None = None) -> Reconstruction:
    t = index / 100.0 if time_s is None else time_s
    return Reconstruction(index, t, NAMES, xyz, np.zeros(len(NAMES)))


def _pose(body: str, index: int, position: list[float], q: list[float], markers: int) -> BodyPose:
    return BodyPose(body, index, index / 100.0, np.array(position), np.array(q), markers, 0.21)


def test_exact_file_content(tmp_path: Path) -> None:
    xyz = np.zeros((len(NAMES), 3))
    xyz[[2, 3, 4, 6]] = np.nan  # frame 1: drone1 has 1 marker seen, the wand 2
    out = tmp_path / "poses.csv"
    with PosesWriter() as writer:
        writer.open(out, _marker_set())
        assert writer.bodies == ("drone1", "wand, long")
        writer.write_frame(
            _rec(0, np.zeros((len(NAMES), 3))),
            [
                _pose("drone1", 0, [-412.31, 220.05, 1034.77], [0.9239, 0.0, 0.0, 0.3827], 4),
                _pose("wand, long", 0, [1.0, -2.0, 3.5], [1.0, -0.0, 0.0, 0.0], 3),
            ],
        )
        writer.write_frame(_rec(1, xyz), [None, None])
        # A later frame, not the next one: written with its own index.
        writer.write_frame(
            _rec(5, np.zeros((len(NAMES), 3))),
            [_pose("drone1", 5, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0], 3), None],
        )
        assert (writer.frames_written, writer.rows_written) == (3, 6)
    assert out.read_text(encoding="utf-8") == (
        "frame,time_s,body,x_mm,y_mm,z_mm,qw,qx,qy,qz,markers,residual_mm\n"
        "0,0.000000,drone1,-412.310000,220.050000,1034.770000,"
        "0.923900000,0.000000000,0.000000000,0.382700000,4,0.210000\n"
        '0,0.000000,"wand, long",1.000000,-2.000000,3.500000,'
        "1.000000000,0.000000000,0.000000000,0.000000000,3,0.210000\n"
        "1,0.010000,drone1,,,,,,,,1,\n"
        '1,0.010000,"wand, long",,,,,,,,2,\n'
        "5,0.050000,drone1,0.000000,0.000000,1.000000,"
        "0.000000000,1.000000000,0.000000000,0.000000000,3,0.210000\n"
        '5,0.050000,"wand, long",,,,,,,,3,\n'
    )
    assert HEADER[0] == "frame" and len(HEADER) == 12


def test_rows_are_on_disk_after_each_frame(tmp_path: Path) -> None:
    out = tmp_path / "poses.csv"
    writer = PosesWriter()
    writer.open(out, _marker_set())
    writer.write_frame(_rec(0, np.zeros((len(NAMES), 3))), [None, None])
    # Not closed (a crash would leave it so): the frame is already in the file.
    assert out.read_text().count("\n") == 3
    writer.close()
    writer.close()


def test_round_trip_with_the_solver_in_metres(tmp_path: Path) -> None:
    marker_set = _marker_set()
    solver = RigidBodySolver(marker_set, units="m")  # the calibration is metres
    rng = np.random.default_rng(0)
    out = tmp_path / "poses.csv"
    written = []
    with PosesWriter() as writer:
        writer.open(out, marker_set)  # the solver's poses are mm: no scale
        for i in range(30):
            r = rotation_from_vector([0.0, 0.0, 0.2 * i])
            xyz = np.vstack([np.zeros((1, 3)), POSITIONS[1:] @ r.T + [10.0 * i, 0.0, 1000.0]])
            xyz += rng.normal(0, 0.2, xyz.shape)
            if i == 7:
                xyz[[1, 2]] = np.nan  # drone1 lost this frame
            poses = solver.solve(_rec(i, xyz / 1000.0))
            writer.write_frame(_rec(i, xyz), poses)
            written.append(poses)
    table = read_poses(out)
    assert table.bodies == ("drone1", "wand, long")
    np.testing.assert_array_equal(table.frames, np.arange(30))
    np.testing.assert_allclose(table.time_s, np.arange(30) / 100.0)
    assert not table.found[7, 0] and table.markers[7, 0] == 2
    assert np.isnan(table.residual_mm[7, 0]) and np.isnan(table.quaternion[7, 0]).all()
    for i, poses in enumerate(written):
        for j, pose in enumerate(poses):
            if pose is None:
                continue
            # 6 decimals of mm, 9 of the quaternion.
            np.testing.assert_allclose(table.position_mm[i, j], pose.position_mm, atol=5e-7)
            np.testing.assert_allclose(table.quaternion[i, j], pose.quaternion, atol=5e-10)
            assert table.markers[i, j] == pose.markers
            assert table.residual_mm[i, j] == pytest.approx(pose.residual_mm, abs=5e-7)
    assert table.position_mm[20, 0, 2] == pytest.approx(1000.0, abs=1.0)  # mm, not m


def test_scale_to_mm(tmp_path: Path) -> None:
    out = tmp_path / "poses.csv"
    with PosesWriter() as writer:
        writer.open(out, _marker_set(), scale_to_mm=1000.0)
        pose = BodyPose(
            "drone1", 0, 0.0, np.array([0.5, -1.0, 1.25]), np.array([1, 0, 0, 0]), 4, 0.0002
        )
        writer.write_frame(_rec(0, np.zeros((len(NAMES), 3))), [pose, None])
    table = read_poses(out)
    np.testing.assert_allclose(table.position_mm[0, 0], [500.0, -1000.0, 1250.0])
    assert table.residual_mm[0, 0] == pytest.approx(0.2)


def test_writer_refuses_bad_use(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        PosesWriter().open(tmp_path / "no" / "p.csv", _marker_set())
    no_bodies = marker_set_from_positions(NAMES, POSITIONS)
    with pytest.raises(InputError, match="no rigid body"):
        PosesWriter().open(tmp_path / "p.csv", no_bodies)
    writer = PosesWriter()
    with pytest.raises(ValueError, match="not open"):
        writer.write_frame(_rec(0, np.zeros((8, 3))), [None, None])
    writer.open(tmp_path / "p.csv", _marker_set())
    with pytest.raises(ValueError, match="2 rigid bodies"):
        writer.write_frame(_rec(0, np.zeros((8, 3))), [None])
    wrong = _pose("wand, long", 0, [0, 0, 0], [1, 0, 0, 0], 3)
    with pytest.raises(ValueError, match="given for rigid body 'drone1'"):
        writer.write_frame(_rec(0, np.zeros((8, 3))), [wrong, None])
    writer.write_frame(_rec(3, np.zeros((8, 3))), [None, None])
    with pytest.raises(ValueError, match="must increase"):
        writer.write_frame(_rec(3, np.zeros((8, 3))), [None, None])
    writer.close()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("frame,time_s,body\n", "line 1: expected the header"),
        (",".join(HEADER) + "\n0,0.0,b,1,2,3,1,0,0,0,4\n", "line 2: 11 cells"),
        (",".join(HEADER) + "\n0,0.0,b,1,2,x,1,0,0,0,4,0.1\n", "line 2: a cell is not a number"),
        (",".join(HEADER) + "\n0,0.0,b,1,2,,1,0,0,0,4,0.1\n", "all filled or all empty"),
        (",".join(HEADER) + "\n0,0.0,b,,,,,,,,0,\n0,0.0,b,,,,,,,,0,\n", "line 3: body 'b' twice"),
        (",".join(HEADER) + "\n2,0.0,b,,,,,,,,0,\n1,0.0,b,,,,,,,,0,\n", "frame 1 after frame 2"),
    ],
)
def test_bad_files_name_the_file_and_line(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad_poses.csv"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(InputError, match=message) as info:
        read_poses(path)
    assert "bad_poses.csv" in str(info.value)
    with pytest.raises(InputError, match=r"missing\.csv"):
        read_poses(tmp_path / "missing.csv")
