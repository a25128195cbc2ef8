"""Our TRC read back by OpenSim's own reader (skipped where the opensim wheel is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.io.trc import read_trc, write_trc

osim = pytest.importorskip("opensim")


def test_opensim_reads_our_trc_unchanged(data_dir: Path, tmp_path: Path) -> None:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    walk.xyz[10:15, 3] = np.nan  # a gap: empty cells, read by OpenSim as NaN
    write_trc(walk, tmp_path / "ours.trc")
    table = osim.TimeSeriesTableVec3(str(tmp_path / "ours.trc"))
    assert table.getNumRows() == walk.n_frames and table.getNumColumns() == walk.n_markers
    assert list(table.getColumnLabels()) == walk.names
    assert float(table.getTableMetaDataAsString("DataRate")) == 60.0
    assert table.getTableMetaDataAsString("Units") == "mm"
    times = np.array(table.getIndependentColumn())
    np.testing.assert_allclose(times, np.arange(walk.n_frames) / 60.0, atol=1e-6)
    got = np.empty_like(walk.xyz)
    for m in range(walk.n_markers):
        column = table.getDependentColumnAtIndex(m)
        for f in range(walk.n_frames):
            v = column[f]
            got[f, m] = (v.get(0), v.get(1), v.get(2))
    assert np.array_equal(np.isnan(got), np.isnan(walk.xyz))
    assert np.nanmax(np.abs(got - walk.xyz)) < 1e-4
