"""A recorded trajectory file to TRC, C3D, CSV or a skeleton-solved BVH.

Shared by ``openmocap-studio export`` and the studio's export dialog. For a .bvh
output the markers are solved into a skeleton (:mod:`.skeleton_solve`): a BVH
file (markers named after its joints, or a ``{joint: marker}`` map) or bones
between named markers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh import BvhFile, read_bvh, write_bvh
from openmocap_studio.io.trajectory_file import read_trajectories, write_trajectories
from openmocap_studio.io.writers import writer_for_path
from openmocap_studio.pipeline.skeleton_solve import (
    SkeletonSolve,
    skeleton_from_bones,
    solve_skeleton,
)

EXPORT_TYPES = (".trc", ".c3d", ".csv", ".bvh")


@dataclass
class ExportResult:
    """What :func:`export_take` wrote: ``frames`` and, for BVH, the ``solve``."""

    path: Path
    frames: int
    solve: SkeletonSolve | None = None

    def summary(self) -> str:
        text = f"{self.path.name}: {self.frames} frames"
        if self.solve is not None:
            worst = max(self.solve.per_joint_rms.items(), key=lambda kv: kv[1])
            text += (
                f", skeleton solve FK RMS {self.solve.rms_mm:.2f} mm"
                f" (worst {worst[0]} {worst[1]:.2f} mm), scale {self.solve.scale:.4g}"
            )
        return text


def export_take(
    source: str | PathLike[str],
    output: str | PathLike[str],
    *,
    skeleton: BvhFile | str | PathLike[str] | None = None,
    joint_markers: dict[str, str] | None = None,
    bones: Sequence[tuple[str, str]] | None = None,
    zeros_as_missing: bool = False,
    progress: Callable[[float], None] | None = None,
) -> ExportResult:
    """Read ``source`` (.trc/.c3d/.csv) and write ``output`` by its extension.

    A .bvh needs ``skeleton`` (a BvhFile or its path) or ``bones`` (``(parent, child)``
    marker names; the rest pose is the first complete frame). ``progress`` gets 0..1.
    """
    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in EXPORT_TYPES:
        raise InputError(
            f"unknown output type {suffix or '(none)'!r} (use .trc, .c3d, .csv, .bvh)", output
        )
    if suffix == ".bvh" and skeleton is None and not bones:
        raise InputError("a BVH export needs a skeleton (--skeleton SKEL.bvh) or bones", output)
    if suffix != ".bvh":
        writer_for_path(output)  # a missing writer fails before the read
    trajectories = read_trajectories(source, zeros_as_missing=zeros_as_missing)
    if progress is not None:
        progress(0.1)
    if suffix != ".bvh":
        write_trajectories(trajectories, output)
        if progress is not None:
            progress(1.0)
        return ExportResult(output, trajectories.n_frames)
    if trajectories.units == "m":  # the solve and the file are in mm
        trajectories.xyz = trajectories.xyz * 1000.0
        trajectories.units = "mm"
    if skeleton is None:
        bvh = skeleton_from_bones(trajectories, list(bones or ()))
    else:
        bvh = skeleton if isinstance(skeleton, BvhFile) else read_bvh(skeleton)

    def solve_progress(fraction: float) -> None:
        if progress is not None:
            progress(0.1 + 0.85 * fraction)

    solve = solve_skeleton(trajectories, bvh, joint_markers, progress=solve_progress)
    write_bvh(solve.bvh, output)
    if progress is not None:
        progress(1.0)
    return ExportResult(output, trajectories.n_frames, solve)
