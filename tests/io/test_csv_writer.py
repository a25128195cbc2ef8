"""CSV trajectories: header, numbering shared with TRC, empty cells, round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.csv_writer import CsvWriter, read_csv_trajectories
from openmocap_studio.io.output_writer import WRITERS
from openmocap_studio.model.reconstruction import Reconstruction

NAMES = ("LKNE", "RKNE", "head, top")


def _rec(index: int, xyz: np.ndarray) -> Reconstruction:
    return Reconstruction(index, 0.0, NAMES, xyz, np.full(len(NAMES), np.nan))


def test_layout_and_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    truth = rng.uniform(-3000, 3000, (8, 3, 3))
    truth[2, 1] = np.nan
    path = tmp_path / "out.csv"
    with CsvWriter() as writer:
        writer.open(path, NAMES, 50.0)
        for i in range(8):
            if i == 5:
                continue  # a frame lost everywhere: kept as an empty row
            writer.write_frame(_rec(100 + i, truth[i]))
    lines = path.read_text().split("\n")
    assert lines[0] == (
        'frame,time_s,LKNE_x,LKNE_y,LKNE_z,RKNE_x,RKNE_y,RKNE_z,"head, top_x","head, top_y",'
        '"head, top_z"'
    )
    assert lines[1].startswith("1,0.000000,")
    assert lines[3].split(",")[5:8] == ["", "", ""]  # missing: empty cells
    assert lines[6] == "6,0.100000" + "," * 9
    truth[5] = np.nan
    back = read_csv_trajectories(path)
    assert back.names == list(NAMES) and back.n_frames == 8 and back.first_frame == 1
    assert back.rate_hz == pytest.approx(50.0)
    np.testing.assert_array_equal(np.isnan(back.xyz), np.isnan(truth))
    ok = np.isfinite(truth)
    assert np.max(np.abs(back.xyz[ok] - truth[ok])) < 1e-4


def test_flushed_after_every_frame(tmp_path: Path) -> None:
    path = tmp_path / "live.csv"
    writer = CsvWriter()
    writer.open(path, NAMES, 100.0)
    for i in range(3):
        writer.write_frame(_rec(i, np.full((3, 3), float(i))))
    back = read_csv_trajectories(path)  # not closed yet
    assert back.n_frames == 3 and np.all(back.xyz[2] == 2.0)
    writer.close()


def test_registered_and_shares_the_checks(tmp_path: Path) -> None:
    assert WRITERS.get("csv") is CsvWriter and CsvWriter.extension == ".csv"
    with pytest.raises(InputError, match=r"missing/x\.csv: folder .* does not exist"):
        CsvWriter().open(tmp_path / "missing" / "x.csv", NAMES, 100.0)


def test_bad_csv_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("frame,time,A_x,A_y,A_z\n")
    with pytest.raises(InputError, match=r"bad.csv: line 1: expected 'frame,time_s"):
        read_csv_trajectories(path)
    path.write_text("frame,time_s,A_x,A_y,A_z\n1,0.0,1,2\n")
    with pytest.raises(InputError, match=r"bad.csv: line 2: 4 cells, expected 5"):
        read_csv_trajectories(path)
    path.write_text("frame,time_s,A_x,A_y,A_z\n1,0.0,1,2,3\n")
    with pytest.raises(InputError, match="cannot tell the frame rate"):
        read_csv_trajectories(path)
    assert read_csv_trajectories(path, rate_hz=30.0).rate_hz == 30.0
