"""``openmocap-studio clean IN OUT``: post-process a trajectory file.

Steps run in a fixed order: spike removal (spikes become gaps), rigid-body fill,
spline fill, low-pass. Each step prints what it changed to stderr; OUT's path is
the only line on stdout. IN and OUT are TRC, C3D or CSV (by extension).
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from openmocap_studio.errors import InputError

# numpy, the readers / writers and the post-processing are imported where used, so
# that building the command line (--help, --version) stays light.
if TYPE_CHECKING:
    from openmocap_studio.model.trajectory import MarkerTrajectories
    from openmocap_studio.pipeline.postprocessing import ChangeReport


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "clean",
        help="fill gaps, remove spikes, low-pass a TRC / C3D / CSV",
        description="Post-process IN into OUT (TRC, C3D or CSV by extension): "
        "--despike, then --rigid-fill, then --fill-gaps, then --lowpass.",
    )
    p.add_argument("input", metavar="IN", help="trajectory file (.trc, .c3d, .csv)")
    p.add_argument("output", metavar="OUT", help="result (.trc, .c3d, .csv)")
    p.add_argument(
        "--fill-gaps",
        type=int,
        metavar="N",
        help="fill gaps of at most N frames with a cubic spline (and limit --rigid-fill)",
    )
    p.add_argument(
        "--rigid-fill",
        action="store_true",
        help="fill gaps from three markers that move rigidly with the missing one",
    )
    p.add_argument("--despike", action="store_true", help="remove single-frame spikes")
    p.add_argument("--lowpass", type=float, metavar="HZ", help="zero-phase Butterworth cut-off")
    p.add_argument("--zeros-as-missing", action="store_true", help="read (0, 0, 0) as missing")
    p.set_defaults(func=run)
    return p


def clean(
    trajectories: MarkerTrajectories,
    *,
    fill_gaps: int | None = None,
    rigid_fill: bool = False,
    despike: bool = False,
    lowpass_hz: float | None = None,
) -> tuple[MarkerTrajectories, list[ChangeReport]]:
    """The ``clean`` steps on ``trajectories`` (in the order of the module docstring)."""
    from openmocap_studio.pipeline.postprocessing import (
        fill_gaps_rigid,
        fill_gaps_spline,
        lowpass,
        remove_spikes,
    )

    reports: list[ChangeReport] = []
    if despike:
        trajectories, report = remove_spikes(trajectories)
        reports.append(report)
    if rigid_fill:
        trajectories, report = fill_gaps_rigid(trajectories, fill_gaps)
        reports.append(report)
    if fill_gaps is not None:
        trajectories, report = fill_gaps_spline(trajectories, fill_gaps)
        reports.append(report)
    if lowpass_hz is not None:
        trajectories, report = lowpass(trajectories, lowpass_hz)
        reports.append(report)
    return trajectories, reports


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from openmocap_studio.io.trajectory_file import read_trajectories, write_trajectories
    from openmocap_studio.io.writers import writer_for_path

    if args.fill_gaps is None and not (args.rigid_fill or args.despike or args.lowpass):
        raise InputError("nothing to do (give --fill-gaps, --rigid-fill, --despike or --lowpass)")
    if args.fill_gaps is not None and args.fill_gaps < 1:
        raise InputError(f"{args.fill_gaps} must be >= 1 frame", "--fill-gaps")
    writer_for_path(args.output)  # a bad output type fails before the work
    trajectories = read_trajectories(args.input, zeros_as_missing=args.zeros_as_missing)
    before = int(np.isnan(trajectories.xyz[..., 0]).sum())
    cleaned, reports = clean(
        trajectories,
        fill_gaps=args.fill_gaps,
        rigid_fill=args.rigid_fill,
        despike=args.despike,
        lowpass_hz=args.lowpass,
    )
    for report in reports:
        print(report.summary(), file=sys.stderr)
        for reason in report.skipped[:5]:
            print(f"  left alone: {reason}", file=sys.stderr)
        if len(report.skipped) > 5:
            print(f"  ... and {len(report.skipped) - 5} more", file=sys.stderr)
    after = int(np.isnan(cleaned.xyz[..., 0]).sum())
    print(f"missing samples: {before} -> {after}", file=sys.stderr)
    write_trajectories(cleaned, args.output)
    print(args.output)
    return 0
