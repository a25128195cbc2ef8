"""``openmocap-studio markerset``: learn a marker set from a labelled take (spec §6, §7).

The take is reconstructed as ``process`` does it (same detector options, same
stages), and the marker set is learned from the labelled 3D trajectories
(pipeline/labelling/learn.py): reference pose, distance statistics, segments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from openmocap_studio.commands.process import add_run_options, add_stage_options
from openmocap_studio.commands.progress import ProgressBar
from openmocap_studio.errors import InputError

# numpy, the readers and the pipeline are imported in run(), so that building the
# command line (--help, --version) stays light.
if TYPE_CHECKING:
    from openmocap_studio.model.trajectory import MarkerTrajectories
    from openmocap_studio.pipeline.runner import FrameSetResult

# Defaults of pipeline/labelling/learn.py, repeated so --help imports no numpy
# (tests/commands/test_markerset_command.py checks they agree).
DEFAULT_SEGMENT_STD_MM = 5.0
DEFAULT_MIN_FRAMES = 10


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "markerset",
        help="learn a marker set (segments, distances) from a labelled take",
        description="Reconstruct TAKE with its labels, as `process` does, and learn the "
        "marker set of the subject: a reference pose, every marker pair's distance "
        "statistics and the segments whose markers keep their distances (written "
        "non-rigid: mark rigid bodies by hand). Writes MARKERSET.json (spec §7).",
    )
    p.add_argument("take", metavar="TAKE", help="take folder (or its take.json)")
    p.add_argument("--calibration", required=True, metavar="CAL.json")
    p.add_argument("--labels", required=True, metavar="LABELS.json")
    p.add_argument("-o", "--output", required=True, metavar="MARKERSET.json")
    add_stage_options(p)
    p.add_argument(
        "--segment-std-mm",
        type=float,
        default=DEFAULT_SEGMENT_STD_MM,
        metavar="MM",
        help="largest spread (std) of the distance between two markers of one segment "
        f"(default {DEFAULT_SEGMENT_STD_MM:g}; skin markers on one bone: a few mm)",
    )
    p.add_argument(
        "--min-frames",
        type=int,
        default=DEFAULT_MIN_FRAMES,
        metavar="N",
        help="fewest frames two markers must be seen together in to learn their "
        f"distance (default {DEFAULT_MIN_FRAMES})",
    )
    add_run_options(p)
    # What settings_from_args (commands/process.py) reads and this command has no flag for.
    p.set_defaults(func=run, no_feedback=False)
    return p


def _check_learning_options(args: argparse.Namespace) -> None:
    if not args.segment_std_mm > 0:
        raise InputError(
            f"must be a positive number, got {args.segment_std_mm}", "--segment-std-mm"
        )
    if args.min_frames < 1:
        raise InputError(f"must be at least 1, got {args.min_frames}", "--min-frames")


def trajectories_from_frames(
    results: list[FrameSetResult], names: tuple[str, ...], rate_hz: float, units: str
) -> MarkerTrajectories:
    """The reconstructed frames as trajectories, by frame index.

    Args:
        results: every frame set processed (any order, each index once).
        names: the session's M marker names (each reconstruction's order).
        rate_hz: the take's frame rate; units: the calibration's.

    Returns:
        ``xyz`` ``(F, M, 3)`` float64 in ``units`` (NaN where not reconstructed), one
        row per frame index from 0 to the last processed (rows of frames never
        processed are NaN).
    """
    import numpy as np

    from openmocap_studio.model.trajectory import MarkerTrajectories

    count = max((r.index for r in results), default=-1) + 1
    xyz = np.full((count, len(names), 3), np.nan)
    time_s = np.arange(count) / rate_hz
    for r in results:
        rec = r.reconstruction
        xyz[r.index] = rec.xyz
        time_s[r.index] = rec.time_s
    return MarkerTrajectories(list(names), xyz, rate_hz, units, first_frame=1, time_s=time_s)


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.commands.process import damaged_summary, settings_from_args
    from openmocap_studio.commands.process import warn_damaged_frame as warn_damaged
    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.labels_file import read_labels
    from openmocap_studio.io.markerset_file import write_marker_set
    from openmocap_studio.io.take import read_take
    from openmocap_studio.pipeline.labelling.learn import frames_used, learn_marker_set
    from openmocap_studio.pipeline.runner import run_take, validate_inputs

    _check_learning_options(args)
    out = Path(args.output)
    if not out.parent.is_dir():  # before the take is processed, not after
        raise InputError(f"folder {str(out.parent)!r} does not exist", out)
    take = read_take(args.take)
    calibration = read_calibration(args.calibration)
    labels = read_labels(args.labels)
    settings = settings_from_args(args, take)
    settings.make_detector(), settings.make_tracker(), settings.make_reconstructor()
    validate_inputs(take, calibration, labels, args.calibration, args.labels)
    bar = ProgressBar("markerset", force=False) if not args.quiet else None

    def say(line: str) -> None:
        if not args.quiet:
            print(f"detector {line}", file=sys.stderr)

    results: list[FrameSetResult] = []
    summary = run_take(
        take,
        calibration,
        labels,
        (),
        settings,
        progress=bar,
        on_frame=results.append,
        report=say,
        strict=args.strict,
        on_damaged=warn_damaged(bar),
    )
    if bar is not None:
        pct = 100.0 * summary.reconstructed / max(summary.marker_frames, 1)
        bar.finish(f"{summary.frame_sets_per_s:.0f} frame sets/s, {pct:.1f} % marker-frames")
    if (line := damaged_summary(summary.damaged_frames)) is not None:
        print(line, file=sys.stderr)
    for cam_id, names in summary.unmatched_clicks.items():
        print(f"warning: {cam_id}: no POI near the click for {', '.join(names)}", file=sys.stderr)
    trajectories = trajectories_from_frames(results, summary.names, take.fps, calibration.units)
    used = frames_used(trajectories)
    if used == 0:
        raise InputError(
            "no frame has two markers reconstructed: nothing to learn a marker set from "
            "(do the labels and the calibration belong to this take?)",
            take.path,
        )
    marker_set = learn_marker_set(
        trajectories, segment_std_mm=args.segment_std_mm, min_frames=args.min_frames
    )
    write_marker_set(marker_set, out)
    print(
        f"{out}: {len(marker_set)} markers, {len(marker_set.segments)} segments, "
        f"{used} of {trajectories.n_frames} frames used"
    )
    return 0
