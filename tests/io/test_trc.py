"""TRC reading (real files) and incremental writing (numbering, gaps, crash safety)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import WRITERS
from openmocap_studio.io.trc import TrcWriter, read_trc, write_trc
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories

NAMES = ("LASI", "RASI", "LKNE", "RKNE")


def _trajectories(frames: int = 40, seed: int = 3) -> MarkerTrajectories:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-2000.0, 2000.0, (frames, len(NAMES), 3))
    xyz[5, 1] = np.nan  # gaps: one frame, a run, and the first frame
    xyz[10:14, 2] = np.nan
    xyz[0, 3] = np.nan
    return MarkerTrajectories(list(NAMES), xyz, rate_hz=120.0)


def _rec(index: int, xyz: np.ndarray, names: tuple[str, ...] = NAMES) -> Reconstruction:
    return Reconstruction(index, index / 100.0, names, xyz, np.full(len(names), np.nan))


def _lines(path: Path) -> list[str]:
    return path.read_text().split("\n")


# ---------------------------------------------------------------- real files
REAL = [
    # file, markers, frames, rate, first frame, first time
    ("opensim_gait2354_subject01_walk1.trc", 41, 151, 60.0, 1, 0.0),
    ("opensim_rajagopal_motion_capture_run.trc", 42, 510, 100.0, 23, 0.23),
    ("opensim_hamner_subject02_running.trc", 41, 600, 60.0, 1, 0.0),
    ("opensim_leg39_swing_short.trc", 41, 14, 60.0, 1, -0.033333333),
]


@pytest.mark.parametrize(("name", "markers", "frames", "rate", "first", "t0"), REAL)
def test_shared_real_files_read(
    shared_data: Path, name: str, markers: int, frames: int, rate: float, first: int, t0: float
) -> None:
    trc = read_trc(shared_data / "trajectories" / name)
    assert (trc.n_markers, trc.n_frames, trc.rate_hz, trc.units) == (markers, frames, rate, "mm")
    assert trc.first_frame == first
    assert trc.time_s[0] == pytest.approx(t0)
    # Some of these files round Time to 1 ms (0.017 for 1/60 s).
    assert np.all(np.diff(trc.time_s) == pytest.approx(1.0 / rate, abs=1.01e-3))
    assert len(set(trc.names)) == markers
    assert np.all(np.isfinite(trc.xyz))  # these files have no empty cells


def test_zeros_as_missing_on_hamner(shared_data: Path) -> None:
    path = shared_data / "trajectories" / "opensim_hamner_subject02_running.trc"
    raw = read_trc(path)
    assert np.all(raw.marker("L.Bicep") == 0.0)
    trc = read_trc(path, zeros_as_missing=True)
    assert np.all(np.isnan(trc.marker("L.Bicep")))
    others = [n for n in trc.names if n != "L.Bicep"]
    assert all(np.all(np.isfinite(trc.marker(n))) for n in others)


def test_project_copies_read(data_dir: Path) -> None:
    gait = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    assert (gait.n_markers, gait.n_frames, gait.rate_hz) == (41, 151, 60.0)
    assert gait.names[:3] == ["R.ASIS", "L.ASIS", "V.Sacral"] and gait.names[-1] == "Top.Head"
    # First row of the file, kept in the file's own axes (Y up, no conversion).
    np.testing.assert_allclose(gait.xyz[0, 0], [617.24762, 1055.27502, 170.78198])
    assert gait.time_s[-1] == pytest.approx(2.5)
    leg = read_trc(data_dir / "opensim_leg39_swing_short.trc")
    assert (leg.n_markers, leg.n_frames, leg.rate_hz) == (41, 14, 60.0)
    assert leg.time_s[0] == pytest.approx(-0.033333333)
    np.testing.assert_allclose(leg.xyz[0, 0], [-26.4161319, -31.4134824, 132.175779])


def test_real_file_survives_write_and_read(data_dir: Path, tmp_path: Path) -> None:
    gait = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    write_trc(gait, tmp_path / "copy.trc")
    back = read_trc(tmp_path / "copy.trc")
    assert back.names == gait.names and back.n_frames == 151
    np.testing.assert_allclose(back.xyz, gait.xyz, atol=1e-6, rtol=0)
    # The writer's times are index / rate; the file's were rounded to 1 ms.
    np.testing.assert_allclose(back.time_s, np.arange(151) / 60.0, atol=1e-6)
    np.testing.assert_allclose(back.time_s, gait.time_s, atol=5e-4)


# ------------------------------------------------------------------- writing
def test_round_trip_to_1e4_mm_with_gaps(tmp_path: Path) -> None:
    trajectories = _trajectories()
    trajectories.xyz[7, 0] = [1234.56789012, -0.00004999, 9876.54321098]
    path = tmp_path / "walk.trc"
    write_trc(trajectories, path)
    back = read_trc(path)
    assert back.names == list(NAMES) and back.rate_hz == 120.0 and back.units == "mm"
    assert back.first_frame == 1
    np.testing.assert_array_equal(np.isnan(back.xyz), np.isnan(trajectories.xyz))
    ok = np.isfinite(trajectories.xyz)
    assert np.max(np.abs(back.xyz[ok] - trajectories.xyz[ok])) < 1e-4
    np.testing.assert_allclose(back.time_s, np.arange(40) / 120.0, atol=1e-6)


def test_metres_keep_precision(tmp_path: Path) -> None:
    trajectories = _trajectories()
    trajectories.xyz /= 1000.0
    trajectories.units = "m"
    write_trc(trajectories, tmp_path / "m.trc")
    back = read_trc(tmp_path / "m.trc")
    assert back.units == "m"
    ok = np.isfinite(trajectories.xyz)
    assert np.max(np.abs(back.xyz[ok] - trajectories.xyz[ok])) < 1e-7  # 1e-4 mm


def test_header_layout_and_first_frame_is_row_one(tmp_path: Path) -> None:
    path = tmp_path / "take.trc"
    with TrcWriter() as writer:
        writer.open(path, NAMES, 100.0, "mm")
        for index in range(37, 40):  # a session that starts at index 37
            writer.write_frame(_rec(index, np.arange(12.0).reshape(4, 3) + index))
    lines = _lines(path)
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\ttake.trc"
    assert lines[1].split("\t") == [
        "DataRate",
        "CameraRate",
        "NumFrames",
        "NumMarkers",
        "Units",
        "OrigDataRate",
        "OrigDataStartFrame",
        "OrigNumFrames",
    ]
    assert lines[2].split("\t") == ["100", "100", "         3", "4", "mm", "100", "1", "         3"]
    assert lines[3] == "Frame#\tTime\tLASI\t\t\tRASI\t\t\tLKNE\t\t\tRKNE\t\t"
    assert lines[4] == "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tY3\tZ3\tX4\tY4\tZ4"
    first = lines[5].split("\t")
    assert first[:5] == ["1", "0.000000", "37.000000", "38.000000", "39.000000"]
    assert [row.split("\t")[:2] for row in lines[6:8]] == [["2", "0.010000"], ["3", "0.020000"]]
    assert lines[8] == "" and len(lines) == 9
    assert all(len(row.split("\t")) == 2 + 3 * len(NAMES) for row in lines[5:8])


def test_missing_marker_is_empty_cells_never_zeros(tmp_path: Path) -> None:
    path = tmp_path / "gap.trc"
    xyz = np.array([[1.0, 2.0, 3.0], [np.nan] * 3, [0.0, 0.0, 0.0], [4.0, np.nan, 6.0]])
    with TrcWriter() as writer:
        writer.open(path, NAMES, 50.0)
        writer.write_frame(_rec(0, xyz))
    row = _lines(path)[5]
    assert (
        row == "1\t0.000000\t1.000000\t2.000000\t3.000000\t\t\t\t0.000000\t0.000000\t0.000000\t\t\t"
    )
    back = read_trc(path)
    assert np.all(np.isnan(back.xyz[0, 1])) and np.all(np.isnan(back.xyz[0, 3]))
    np.testing.assert_array_equal(back.xyz[0, 2], [0.0, 0.0, 0.0])  # a real zero stays


def test_killed_writer_leaves_a_valid_file(tmp_path: Path) -> None:
    """Write 5 frames and never close (as if the process were killed)."""
    path = tmp_path / "live.trc"
    writer = TrcWriter()
    writer.open(path, NAMES, 100.0)
    truth = np.arange(5 * 12, dtype=float).reshape(5, 4, 3) * 1.25
    for i in range(5):
        writer.write_frame(_rec(i, truth[i]))
        assert _lines(path)[2].split("\t")[2].strip() == str(i + 1)
    values = _lines(path)[2].split("\t")
    assert values[2] == "         5" and values[7] == "         5"
    back = read_trc(path)
    assert back.n_frames == 5
    np.testing.assert_allclose(back.xyz, truth, atol=1e-9)
    writer.close()
    writer.close()  # idempotent
    assert read_trc(path).n_frames == 5


def test_row_cut_by_a_kill_is_dropped(tmp_path: Path) -> None:
    """A kill in the middle of writing row 4: the header still counts 3 rows."""
    path = tmp_path / "cut.trc"
    writer = TrcWriter()
    writer.open(path, NAMES, 100.0)
    for i in range(3):
        writer.write_frame(_rec(i, np.full((4, 3), 1.5 + i)))
    with open(path, "a") as handle:
        handle.write("4\t0.030000\t1.2")  # half a row, no newline
    back = read_trc(path)
    assert back.n_frames == 3
    np.testing.assert_array_equal(back.xyz[2], np.full((4, 3), 3.5))
    writer.close()
    # A file from another tool without a final newline keeps its last row.
    text = path.read_text().replace("\n4\t0.030000\t1.2", "")
    path.write_text(text.rstrip("\n"))
    assert read_trc(path).n_frames == 3


def test_skipped_indices_become_empty_rows(tmp_path: Path) -> None:
    path = tmp_path / "jump.trc"
    with TrcWriter() as writer:
        writer.open(path, NAMES, 100.0)
        for index in (10, 11, 14):
            writer.write_frame(_rec(index, np.ones((4, 3)) * index))
    lines = _lines(path)
    assert lines[2].split("\t")[2] == "         5"
    assert [row.split("\t")[0] for row in lines[5:10]] == ["1", "2", "3", "4", "5"]
    assert lines[7] == "3\t0.020000" + "\t" * 12 and lines[8] == "4\t0.030000" + "\t" * 12
    back = read_trc(path)
    assert back.n_frames == 5
    assert np.all(np.isnan(back.xyz[2:4])) and np.all(back.xyz[4] == 14.0)
    np.testing.assert_allclose(back.time_s, [0.0, 0.01, 0.02, 0.03, 0.04])


def test_names_are_mapped_and_extra_markers_ignored(tmp_path: Path) -> None:
    path = tmp_path / "map.trc"
    with TrcWriter() as writer:
        writer.open(path, NAMES, 100.0)
        rec = _rec(0, [[1, 1, 1], [2, 2, 2], [3, 3, 3]], names=("RKNE", "EXTRA", "LASI"))
        writer.write_frame(rec)
    back = read_trc(path)
    np.testing.assert_array_equal(back.marker("RKNE")[0], [1, 1, 1])
    np.testing.assert_array_equal(back.marker("LASI")[0], [3, 3, 3])
    assert np.all(np.isnan(back.marker("RASI"))) and "EXTRA" not in back.names


def test_a_frame_with_none_of_the_names_is_an_empty_row(tmp_path: Path) -> None:
    path = tmp_path / "none.trc"
    with TrcWriter() as writer:
        writer.open(path, NAMES, 100.0)
        writer.write_frame(_rec(0, np.zeros((0, 3)), names=()))
        writer.write_frame(_rec(1, [[7, 8, 9]], names=("OTHER",)))
    assert _lines(path)[5] == "1\t0.000000" + "\t" * (3 * len(NAMES))
    back = read_trc(path)
    assert back.n_frames == 2 and np.all(np.isnan(back.xyz))


def test_writer_refuses_bad_use(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_folder" / "out.trc"
    with pytest.raises(InputError, match=r"no_such_folder/out\.trc: folder .* does not exist"):
        TrcWriter().open(missing, NAMES, 100.0)
    with pytest.raises(InputError, match="marker names repeat"):
        TrcWriter().open(tmp_path / "a.trc", ("A", "A"), 100.0)
    with pytest.raises(InputError, match="frame rate must be positive"):
        TrcWriter().open(tmp_path / "b.trc", NAMES, 0.0)
    with pytest.raises(InputError, match="tab/newline"):
        TrcWriter().open(tmp_path / "c.trc", ("A\tB",), 100.0)
    writer = TrcWriter()
    with pytest.raises(ValueError, match="not open"):
        writer.write_frame(_rec(0, np.zeros((4, 3))))
    writer.open(tmp_path / "d.trc", NAMES, 100.0)
    writer.write_frame(_rec(3, np.zeros((4, 3))))
    with pytest.raises(ValueError, match="frame 3 after frame 3"):
        writer.write_frame(_rec(3, np.zeros((4, 3))))
    writer.close()
    with pytest.raises(ValueError, match="not open"):
        writer.write_frame(_rec(4, np.zeros((4, 3))))


def test_registered_as_trc() -> None:
    assert WRITERS.get("trc") is TrcWriter and TrcWriter.extension == ".trc"


def test_a_new_session_does_not_append(tmp_path: Path) -> None:
    path = tmp_path / "s.trc"
    for _ in range(2):
        with TrcWriter() as writer:
            writer.open(path, NAMES, 100.0)
            writer.write_frame(_rec(0, np.zeros((4, 3))))
    assert read_trc(path).n_frames == 1


# ------------------------------------------------------------------ bad files
def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


GOOD_HEADER = (
    "PathFileType\t4\t(X/Y/Z)\tx.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
    "OrigNumFrames\n"
    "100\t100\t2\t2\tmm\t100\t1\t2\n"
    "Frame#\tTime\tA\t\t\tB\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
)


def test_tolerant_of_crlf_blank_lines_and_short_rows(tmp_path: Path) -> None:
    text = GOOD_HEADER + "\n1\t0.0\t1\t2\t3\t4\t5\t6\t\t\n2\t0.01\t  7.5\t8\t9\n\n"
    path = _write(tmp_path / "ok.trc", text.replace("\n", "\r\n"))
    trc = read_trc(path)
    assert trc.n_frames == 2 and trc.names == ["A", "B"]
    np.testing.assert_array_equal(trc.xyz[1, 0], [7.5, 8, 9])
    assert np.all(np.isnan(trc.xyz[1, 1]))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("hello\n", "line 1: not a TRC file"),
        (GOOD_HEADER.replace("100\t100", "fast\tfast") + "1\t0\t1\t2\t3\t4\t5\t6\n", "line 3"),
        (GOOD_HEADER.replace("\t2\tmm", "\t3\tmm"), "line 3 says NumMarkers 3 but line 4 names 2"),
        (GOOD_HEADER.replace("Frame#", "Frame"), "line 4: expected 'Frame#'"),
        (GOOD_HEADER.replace("\tB\t", "\tA\t"), "line 4: marker 'A' appears twice"),
        (GOOD_HEADER.replace("mm", ""), "no Units"),
        (GOOD_HEADER + "1\t0.0\t1\t2\t3\t4\tfive\t6\n", r"line 6: B Y 'five' is not a number"),
        (GOOD_HEADER + "1\t0.0\t1\t2\t3\n2\t\t1\t2\t3\n", "line 7: no Time"),
        (GOOD_HEADER + "x\t0.0\t1\t2\t3\n", r"line 6: Frame# 'x' is not a number"),
    ],
)
def test_bad_files_name_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path / "bad.trc", text)
    with pytest.raises(InputError, match=message) as info:
        read_trc(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"gone.trc: file not found"):
        read_trc(tmp_path / "gone.trc")
