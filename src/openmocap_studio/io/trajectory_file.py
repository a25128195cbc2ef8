"""Trajectory files by extension: read a .trc, .c3d or .csv, write through the
output writer for the extension (``io/writers.py``).

Used by ``clean`` and ``export`` on the command line and by the studio's Edit
menu and export dialog. C3D needs ``ezc3d``, loaded only for a .c3d.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.writers import writer_for_path
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories


def read_trajectories(
    path: str | PathLike[str], *, zeros_as_missing: bool = False
) -> MarkerTrajectories:
    """Read a .trc, .c3d or .csv trajectory file; InputError for another extension.
    ``zeros_as_missing``: a marker at exactly (0, 0, 0) is read as missing (NaN)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".trc":
        from openmocap_studio.io.trc import read_trc

        return read_trc(path, zeros_as_missing=zeros_as_missing)
    if suffix == ".c3d":
        from openmocap_studio.io.c3d import read_c3d

        return read_c3d(path, zeros_as_missing=zeros_as_missing)
    if suffix == ".csv":
        from openmocap_studio.io.csv_writer import read_csv_trajectories

        traj = read_csv_trajectories(path)
        if zeros_as_missing:
            traj.xyz[np.all(traj.xyz == 0.0, axis=2)] = np.nan
        return traj
    raise InputError(f"unknown trajectory type {suffix or '(none)'!r} (use .trc, .c3d, .csv)", path)


def write_trajectories(trajectories: MarkerTrajectories, path: str | PathLike[str]) -> None:
    """Write whole trajectories with the writer for ``path``'s extension (frames
    renumbered from 1)."""
    writer = writer_for_path(path)
    names = tuple(trajectories.names)
    nan = np.full(len(names), np.nan)
    with writer:
        writer.open(path, names, trajectories.rate_hz, trajectories.units)
        for i, xyz in enumerate(trajectories.xyz):
            writer.write_frame(Reconstruction(i, i / trajectories.rate_hz, names, xyz, nan))
