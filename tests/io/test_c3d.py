"""C3D writing and reading (ezc3d), checked by the independent ``c3d`` package and
on real files from four commercial systems."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.c3d import C3dWarning, C3dWriter, read_c3d, write_c3d
from openmocap_studio.io.output_writer import WRITERS
from openmocap_studio.io.trc import read_trc, write_trc
from openmocap_studio.io.writers import writer_for_path
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories

c3d_pkg = pytest.importorskip("c3d")


def _walk_with_gaps(data_dir: Path) -> MarkerTrajectories:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    walk.xyz[0, 0] = np.nan  # gaps: the first frame, a run, one sample, the last frame
    walk.xyz[20:31, 5] = np.nan
    walk.xyz[77, 12] = np.nan
    walk.xyz[-1, 40] = np.nan
    return walk


def _read_with_c3d_package(path: Path) -> tuple[list[str], float, np.ndarray]:
    """Labels, rate and ``(F, M, 3)`` points (NaN where residual < 0) via ``c3d``."""
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "No analog data found in file."
        reader = c3d_pkg.Reader(fh)
        labels = [str(label).strip() for label in reader.point_labels]
        frames = []
        for _, points, _ in reader.read_frames():
            xyz = points[:, :3].astype(np.float64)
            xyz[points[:, 3] < 0] = np.nan
            frames.append(xyz)
        return labels, float(reader.point_rate), np.array(frames)


def test_round_trip_trc_c3d_trc_with_gaps(data_dir: Path, tmp_path: Path) -> None:
    walk = _walk_with_gaps(data_dir)
    write_c3d(walk, tmp_path / "walk.c3d")
    back = read_c3d(tmp_path / "walk.c3d")
    write_trc(back, tmp_path / "walk.trc")
    again = read_trc(tmp_path / "walk.trc")
    for got in (back, again):
        assert got.names == walk.names and got.rate_hz == 60.0 and got.units == "mm"
        assert np.array_equal(np.isnan(got.xyz), np.isnan(walk.xyz))  # gaps kept
        assert np.nanmax(np.abs(got.xyz - walk.xyz)) < 1e-4  # mm (|x| < 1677 mm: float32)
    assert again.first_frame == 1 and back.first_frame == 1


def test_float32_precision_beyond_1677_mm(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-8000.0, 8000.0, (30, 3, 3))
    write_c3d(MarkerTrajectories(["a", "b", "c"], xyz, 100.0), tmp_path / "big.c3d")
    back = read_c3d(tmp_path / "big.c3d")
    # Half a float32 step: 2**-24 relative.
    assert np.all(np.abs(back.xyz - xyz) <= np.abs(xyz) * 2.0**-24 + 1e-12)


def test_c3d_package_reads_ours(data_dir: Path, tmp_path: Path) -> None:
    walk = _walk_with_gaps(data_dir)
    write_c3d(walk, tmp_path / "walk.c3d")
    labels, rate, xyz = _read_with_c3d_package(tmp_path / "walk.c3d")
    assert labels == walk.names and rate == 60.0
    assert np.array_equal(np.isnan(xyz), np.isnan(walk.xyz))
    assert np.nanmax(np.abs(xyz - walk.xyz)) < 1e-4


def test_incremental_writer_missing_points_and_skipped_frames(tmp_path: Path) -> None:
    names = ("A", "B")
    path = tmp_path / "live.c3d"
    writer = writer_for_path(path)
    assert isinstance(writer, C3dWriter) and WRITERS.get("c3d") is C3dWriter
    writer.open(path, names, 100.0)
    used = np.array([[True, False, True], [False, False, False]])
    for index in (10, 11, 14):  # 12 and 13 missing everywhere
        xyz = np.array([[index, 2.0, 3.0], [np.nan, np.nan, np.nan]])
        # Markers are mapped by name: the reconstruction lists them reversed plus an extra one.
        writer.write_frame(
            Reconstruction(
                index,
                index / 100.0,
                ("X", "B", "A"),
                np.vstack([[9.0, 9, 9], xyz[::-1]]),
                np.array([0.5, np.nan, 0.25]),
                ("c0", "c1", "c2"),
                np.vstack([[True, True, True], used[::-1]]),
            )
        )
    writer.close()
    writer.close()  # idempotent
    with pytest.warns(C3dWarning, match="70% of the point samples are missing"):
        got = read_c3d(path)
    assert got.n_frames == 5
    assert np.array_equal(got.xyz[:, 0, 0], [10, 11, np.nan, np.nan, 14], equal_nan=True)
    assert np.all(np.isnan(got.xyz[:, 1]))
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = [points for _, points, _ in c3d_pkg.Reader(fh).read_frames()]
    assert frames[0][0, 3] == 0 and frames[0][0, 4] == 0  # present: residual and mask 0
    assert frames[0][1, 3] == -1 and frames[2][0, 3] == -1  # missing: residual -1


def test_checkpoint_leaves_a_valid_file_before_close(tmp_path: Path) -> None:
    path = tmp_path / "cp.c3d"
    writer = C3dWriter(checkpoint_s=0.0)
    writer.open(path, ("A",), 50.0)
    for i in range(3):
        writer.write_frame(Reconstruction(i, i / 50, ("A",), np.array([[i, 0.0, 0.0]]), [0.0]))
    assert read_c3d(path).n_frames == 3  # not closed yet: as a killed process leaves it


def test_writer_refuses_bad_use(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        C3dWriter().open(tmp_path / "no" / "x.c3d", ("A",), 100.0)
    with pytest.raises(InputError, match="repeat"):
        C3dWriter().open(tmp_path / "x.c3d", ("A", "A"), 100.0)
    with pytest.raises(InputError, match="positive"):
        C3dWriter().open(tmp_path / "x.c3d", ("A",), 0.0)
    writer = C3dWriter()
    writer.open(tmp_path / "x.c3d", ("A",), 100.0)
    writer.write_frame(Reconstruction(5, 0.05, ("A",), np.zeros((1, 3)), [0.0]))
    with pytest.raises(ValueError, match="must increase"):
        writer.write_frame(Reconstruction(5, 0.05, ("A",), np.zeros((1, 3)), [0.0]))


def test_not_a_c3d(tmp_path: Path) -> None:
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all" * 10)
    with pytest.raises(InputError, match=r"bad\.c3d"):
        read_c3d(bad)
    with pytest.raises(InputError, match="not found"):
        read_c3d(tmp_path / "none.c3d")


# ---------------------------------------------------------------- real files
REAL = [
    # file, markers, frames, rate, first frame, what the warning must say (None: no warning)
    ("ezc3dtest_Qualisys.c3d", 55, 340, 200.0, 705, None),
    ("ezc3dtest_BTS.c3d", 22, 675, 100.0, 1, r"labels hold spaces.*52% of the point samples"),
    ("ezc3dtest_Vicon.c3d", 51, 580, 100.0, 1, r"2 subjects with label prefixes"),
    ("ezc3dtest_Optotrak.c3d", 54, 29, 30.0, 1, r"header says frames 1-1149 but the file holds 29"),
]


@pytest.mark.parametrize(("name", "markers", "frames", "rate", "first", "warning"), REAL)
def test_real_files(
    shared_data: Path,
    tmp_path: Path,
    name: str,
    markers: int,
    frames: int,
    rate: float,
    first: int,
    warning: str | None,
) -> None:
    path = shared_data / "trajectories" / name
    if warning is None:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got = read_c3d(path)
    else:
        with pytest.warns(C3dWarning, match=warning):
            got = read_c3d(path)
    assert (got.n_markers, got.n_frames, got.rate_hz, got.units) == (markers, frames, rate, "mm")
    assert got.first_frame == first and len(set(got.names)) == markers
    assert got.time_s[0] == pytest.approx((first - 1) / rate)
    # Same points as the independent reader, and they survive our writer.
    labels, _, xyz = _read_with_c3d_package(path)
    assert [lab.strip() for lab in labels] == got.names
    assert np.array_equal(np.isnan(xyz), np.isnan(got.xyz))
    write_c3d(got, tmp_path / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", C3dWarning)  # the same oddities as the original
        back = read_c3d(tmp_path / name)
    assert back.names == got.names
    assert np.array_equal(np.isnan(back.xyz), np.isnan(got.xyz))
    assert np.nanmax(np.abs(back.xyz - got.xyz), initial=0.0) == 0.0  # float32 both ways


def test_scene_from_c3d(shared_data: Path) -> None:
    from openmocap_studio.cameras.scenes import TrajectoryScene

    scene = TrajectoryScene.from_file(shared_data / "trajectories" / "ezc3dtest_Qualisys.c3d")
    assert scene.n_frames == 340 and len(scene.names) == 55 and scene.rate_hz == 200.0
