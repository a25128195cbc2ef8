"""``openmocap-studio process``: reconstruct a take headless (spec §6)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from openmocap_studio.commands.params_options import add_detector_options, detector_for_take
from openmocap_studio.commands.progress import ProgressBar
from openmocap_studio.errors import DamagedFrameError, InputError

# The readers, writers and the pipeline are imported in the functions that use them,
# so that building the command line (--help, --version) stays light.
if TYPE_CHECKING:
    from openmocap_studio.io.output_writer import AbstractOutputWriter
    from openmocap_studio.io.take import TakeInfo
    from openmocap_studio.pipeline.runner import PipelineSettings


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "process",
        help="reconstruct a take folder to TRC / CSV",
        description="Detect, track and reconstruct every frame of TAKE; write OUT "
        "(the writer is chosen by OUT's extension).",
    )
    p.add_argument("take", metavar="TAKE", help="take folder (or its take.json)")
    p.add_argument("--calibration", required=True, metavar="CAL.json")
    p.add_argument("--labels", metavar="LABELS.json", help="named clicks at one frame (spec §3)")
    p.add_argument(
        "--markerset",
        metavar="MARKERSET.json",
        help="label with no clicks from this marker set (spec §7); with --labels, both",
    )
    p.add_argument("-o", "--output", required=True, metavar="OUT", help=".trc or .csv")
    p.add_argument(
        "--poses",
        metavar="POSES.csv",
        help="write the marker set's rigid bodies' poses, one row per body per frame (spec §8)",
    )
    p.add_argument("--labeller", default="marker-set", metavar="NAME")
    add_stage_options(p)
    p.add_argument(
        "--no-feedback",
        action="store_true",
        help="do not feed 3D predictions back to the 2D trackers",
    )
    p.add_argument(
        "--stream",
        metavar="HOST:PORT",
        help="also send every frame over OSC (docs/streaming.md; host 127.0.0.1 if omitted)",
    )
    add_run_options(p)
    p.set_defaults(func=run)
    return p


def add_stage_options(p: argparse.ArgumentParser) -> None:
    """The stages' options of a command that reconstructs a take as ``process``
    does (``process``, ``markerset``): detector, tracker, reconstructor."""
    add_detector_options(p.add_argument_group("detector options (spec §6)"))
    p.add_argument("--tracker", default="alpha-beta", metavar="NAME")
    p.add_argument("--reconstructor", default="linear-eigen", metavar="NAME")
    p.add_argument(
        "--tolerance-px",
        type=float,
        metavar="PX",
        help="reprojection residual over which a camera is dropped for a marker",
    )


def add_run_options(p: argparse.ArgumentParser) -> None:
    """``--strict`` (a damaged frame file is an error) and ``-q``."""
    p.add_argument(
        "--strict",
        action="store_true",
        help="a frame file that cannot be decoded is an error (exit 2), "
        "not a dropped frame with a warning",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def settings_from_args(args: argparse.Namespace, take: TakeInfo) -> PipelineSettings:
    """Pipeline settings from the flags; the detector's from the options given, the
    take's recorded detector settings, else "auto" (see detector_for_take)."""
    from openmocap_studio.pipeline.runner import PipelineSettings

    detector_name, detector, per_camera = detector_for_take(args, take)
    reconstructor: dict[str, object] = {}
    if args.tolerance_px is not None:
        reconstructor["tolerance_px"] = args.tolerance_px
    return PipelineSettings(
        detector=detector_name,
        tracker=args.tracker,
        reconstructor=args.reconstructor,
        detector_params=detector,
        camera_detector_params=per_camera,
        reconstructor_params=reconstructor,
        feedback=not args.no_feedback,
        labeller=getattr(args, "labeller", "marker-set"),
    )


def _say(quiet: bool):
    """Where the detector's automatic choices are reported: stderr (progress)."""

    def say(line: str) -> None:
        if not quiet:
            print(f"detector {line}", file=sys.stderr)

    return say


def warn_damaged_frame(bar: ProgressBar | None):
    """Where a damaged frame is reported: one warning line on stderr (even with
    ``-q``: the output lacks that camera's frame)."""

    def warn(error: DamagedFrameError) -> None:
        if bar is not None and bar.live:
            sys.stderr.write("\n")  # below the progress line, not over it
        print(error.warning, file=sys.stderr, flush=True)

    return warn


def damaged_summary(damaged: dict[str, int]) -> str | None:
    """The summary line of the damaged frames, or None when there were none."""
    total = sum(damaged.values())
    if not total:
        return None
    per = ", ".join(f"{cid} {n}" for cid, n in damaged.items() if n)
    noun = "frame" if total == 1 else "frames"
    return f"warning: {total} damaged {noun} treated as dropped ({per})"


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.labels_file import read_labels
    from openmocap_studio.io.take import read_take
    from openmocap_studio.io.writers import writer_for_path
    from openmocap_studio.pipeline.runner import run_take, session_names, validate_inputs

    if args.labels is None and args.markerset is None:
        raise InputError("give --labels LABELS.json, --markerset MARKERSET.json, or both")
    take = read_take(args.take)
    calibration = read_calibration(args.calibration)
    labels = read_labels(args.labels) if args.labels is not None else None
    marker_set = None
    if args.markerset is not None:
        from openmocap_studio.io.markerset_file import read_marker_set

        marker_set = read_marker_set(args.markerset)
    if args.poses is not None and (marker_set is None or not marker_set.rigid_bodies):
        raise InputError("--poses needs a --markerset with a rigid body (rigid: true)", "--poses")
    settings = settings_from_args(args, take)
    # Build every stage before the output exists: a bad name or parameter leaves no file.
    settings.make_detector(), settings.make_tracker(), settings.make_reconstructor()
    settings.make_labeller(calibration, [], None)
    writer: AbstractOutputWriter = writer_for_path(args.output)
    out = Path(args.output)
    validate_inputs(take, calibration, labels, args.calibration, args.labels or "labels")
    names = session_names(labels, marker_set)
    bar = ProgressBar("process", force=False) if not args.quiet else None
    sinks: list = [writer]
    stream = None
    if args.stream:
        from openmocap_studio.io.osc_stream import OscStreamWriter

        stream = OscStreamWriter()
        stream.open(args.stream, names, take.fps, calibration.units)
    writer.open(out, names, take.fps, calibration.units)
    if marker_set is not None and marker_set.rigid_bodies and (args.poses or stream):
        from openmocap_studio.io.poses_file import PosesWriter
        from openmocap_studio.pipeline.labelling.pose_output import PoseOutput

        pose_sinks: list = []
        if args.poses:
            poses = PosesWriter()
            poses.open(args.poses, marker_set)
            pose_sinks.append(poses)
        if stream is not None:
            pose_sinks.append(stream)  # markers and poses in one bundle per frame
            stream = None
        sinks.append(PoseOutput(marker_set, calibration.units, pose_sinks))
    if stream is not None:
        sinks.append(stream)
    try:
        summary = run_take(
            take,
            calibration,
            labels,
            sinks,
            settings,
            marker_set=marker_set,
            progress=bar,
            report=_say(args.quiet),
            strict=args.strict,
            on_damaged=warn_damaged_frame(bar),
        )
    except BaseException as exc:
        # Keep what was written (no data is lost) under a name that does not look complete.
        for sink in sinks:
            sink.close()
        kept = out.with_name(f"{out.stem}.incomplete{out.suffix}")
        note = ""
        if out.exists():  # a writer may create its file only with the first frame
            out.replace(kept)
            note = f" (frames so far kept in {kept})"
        if isinstance(exc, InputError):
            raise InputError(f"{exc.problem}{note}", exc.source) from None
        raise
    for sink in sinks:
        sink.close()
    if bar is not None:
        pct = 100.0 * summary.reconstructed / max(summary.marker_frames, 1)
        bar.finish(f"{summary.frame_sets_per_s:.0f} frame sets/s, {pct:.1f} % marker-frames")
    if (line := damaged_summary(summary.damaged_frames)) is not None:
        print(line, file=sys.stderr)
    for cam_id, names in summary.unmatched_clicks.items():
        print(f"warning: {cam_id}: no POI near the click for {', '.join(names)}", file=sys.stderr)
    print(out)
    return 0
