"""``openmocap-studio calibrate wand|de|chessboard`` (spec §6).

Progress goes to stderr, the quality summary to stdout; bad input and
calibrations that cannot be trusted exit with code 2 and a message saying what
to do.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from openmocap_studio.commands.params_options import (
    add_detector_options,
    add_params_options,
    detector_for_take,
    params_from_args,
)
from openmocap_studio.commands.progress import ProgressBar
from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.calibration.params import (
    ChessboardParams,
    DEParams,
    WandFloorParams,
    WandParams,
)

# The work (OpenCV, SciPy, the pipeline) is imported in the run functions, so that
# building the command line (--help, --version) stays light.
if TYPE_CHECKING:
    from openmocap_studio.io.take import TakeInfo
    from openmocap_studio.model.calibration import Calibration
    from openmocap_studio.pipeline.calibration import CalibrationResult
    from openmocap_studio.pipeline.calibration.take_samples import TakePOIs


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "calibrate", help="calibrate cameras (wand, differential evolution, chessboard)"
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND", parser_class=type(p))

    w = kinds.add_parser("wand", help="metric calibration of N cameras from a wand take")
    w.add_argument("take", metavar="TAKE")
    w.add_argument("--floor", metavar="LFRAME_TAKE", help="a static take of the L-frame")
    w.add_argument("--intrinsics", metavar="CAL.json", help="starting intrinsics per camera id")
    w.add_argument("-o", "--output", required=True, metavar="CAL.json")
    _calibrator_args(w, WandFloorParams, WandParams)
    _detector_args(w)
    w.set_defaults(func=run_wand)

    d = kinds.add_parser("de", help="self-calibration by differential evolution (unitless)")
    d.add_argument("take", metavar="TAKE")
    d.add_argument("--labels", required=True, metavar="LABELS.json")
    d.add_argument("-o", "--output", required=True, metavar="CAL.json")
    d.add_argument("--reference", metavar="NAME_A,NAME_B,MM", help="a known distance → mm")
    d.add_argument("--frames", type=int, default=None, help="frames to follow the labels over")
    _calibrator_args(d, DEParams)
    _detector_args(d)
    d.set_defaults(func=run_de)

    c = kinds.add_parser("chessboard", help="intrinsics of one camera from board images")
    c.add_argument("images", nargs="+", metavar="IMAGE")
    c.add_argument("-o", "--output", required=True, metavar="INTRINSICS.json")
    _calibrator_args(c, ChessboardParams)
    c.set_defaults(func=run_chessboard)
    p.set_defaults(func=lambda args: _usage(p))
    return p


def _usage(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def _calibrator_args(p: argparse.ArgumentParser, *params_classes: type) -> None:
    """The calibrator's options, generated from its ``Params`` (pipeline/calibration/
    params.py: the dialog's tabs are built from the same classes)."""
    group = p.add_argument_group("calibration options")
    for cls in params_classes:
        add_params_options(group, cls)


def _detector_args(p: argparse.ArgumentParser) -> None:
    add_detector_options(p.add_argument_group("detector options (spec §6)"))
    p.add_argument(
        "--strict",
        action="store_true",
        help="a frame file that cannot be decoded is an error (exit 2), "
        "not a dropped frame with a warning",
    )


def _bar_progress(bar: ProgressBar):
    def progress(fraction: float, cost: float) -> bool:
        bar(round(1000 * fraction), 1000)
        return True

    return progress


def _detect(take: TakeInfo, args: argparse.Namespace, label: str) -> TakePOIs:
    """Every camera's POI centroids per frame (None for dropped frames)."""
    from openmocap_studio.commands.process import damaged_summary
    from openmocap_studio.errors import DamagedFrameError
    from openmocap_studio.pipeline.calibration.take_samples import detect_take

    name, params, per_camera = detector_for_take(args, take)
    bar = ProgressBar(f"detect {label}")

    def report(line: str) -> None:
        print(f"detector {line}", file=sys.stderr)

    damaged: dict[str, int] = {}

    def warn(error: DamagedFrameError) -> None:
        if bar.live:
            sys.stderr.write("\n")  # below the progress line, not over it
        print(error.warning, file=sys.stderr, flush=True)
        damaged[str(error.camera_id)] = damaged.get(str(error.camera_id), 0) + 1

    out = detect_take(
        take,
        name,
        params,
        bar,
        camera_params=per_camera,
        report=report,
        strict=getattr(args, "strict", False),
        on_damaged=warn,
    )
    bar.finish()
    if (line := damaged_summary(damaged)) is not None:
        print(f"{line} in {take.path}", file=sys.stderr)
    return out


def _save(result: CalibrationResult, calibration: Calibration, path: str) -> int:
    from openmocap_studio.io.calibration_file import write_calibration

    write_calibration(calibration, path)
    print(result.quality.summary())
    return 0


def run_wand(args: argparse.Namespace) -> int:
    import numpy as np

    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.take import read_take
    from openmocap_studio.pipeline.calibration.take_samples import (
        calibrate_wand_take,
        wand_samples,
    )

    flow = WandFloorParams(**params_from_args(args, WandFloorParams))  # fail before the work
    params = params_from_args(args, WandParams)
    take = read_take(args.take)
    samples = wand_samples(take, _detect(take, args, "wand"), np.array(flow.wand_mm))
    if args.intrinsics:
        params["intrinsics"] = read_calibration(args.intrinsics)
    floor = None
    if args.floor:
        floor_take = read_take(args.floor)
        floor = (floor_take, _detect(floor_take, args, "L-frame"))
    bar = ProgressBar("calibrate wand")
    done = calibrate_wand_take(
        samples,
        floor,
        floor_params=flow,
        params=params,
        progress=_bar_progress(bar),
        floor_source=str(args.floor),
    )
    bar.finish(f"RMS {done.result.quality.rms_px:.3f} px")
    if floor is not None:
        print(f"floor: L-frame misfit {done.lframe_misfit_mm:.2f} mm")
    else:
        print("floor: none (world = camera 0; show the L-frame with --floor for Z up)")
    return _save(done.result, done.calibration, args.output)


def run_de(args: argparse.Namespace) -> int:
    from openmocap_studio.io.labels_file import read_labels
    from openmocap_studio.io.take import read_take
    from openmocap_studio.pipeline.calibration import CALIBRATORS
    from openmocap_studio.pipeline.calibration.de import Correspondences
    from openmocap_studio.pipeline.calibration.take_samples import follow_labels

    options = params_from_args(args, DEParams)  # bad options fail before the work
    take = read_take(args.take)
    pois = _detect(take, args, "markers")
    points, names = follow_labels(take, pois, read_labels(args.labels), args.labels, args.frames)
    reference = None
    if args.reference:
        try:
            a, b, mm = args.reference.split(",")
            mm_value = float(mm)
        except ValueError:
            raise InputError("must be NAME_A,NAME_B,MM", "--reference") from None
        first = {n: i for i, n in reversed(list(enumerate(names)))}
        if a not in first or b not in first:
            raise InputError(f"{a!r} or {b!r} is not a label", "--reference")
        reference = (first[a], first[b], mm_value)
    obs = Correspondences(
        points,
        [c.id for c in take.cameras],
        [(c.width, c.height) for c in take.cameras],
        tuple(names),
    )
    calibrator = CALIBRATORS.create("differential-evolution", reference=reference, **options)
    bar = ProgressBar("calibrate de")
    result = calibrator.calibrate(obs, _bar_progress(bar))
    bar.finish(f"RMS {result.quality.rms_px:.3f} px")
    return _save(result, result.calibration, args.output)


def run_chessboard(args: argparse.Namespace) -> int:
    import cv2

    from openmocap_studio.pipeline.calibration import CALIBRATORS

    given = params_from_args(args, ChessboardParams)  # bad options fail before the reads
    images = []
    for path in args.images:
        if not Path(path).is_file():
            raise InputError("no such image", path)
        # Board photos are often JPEG, which take readers (lossless only) refuse.
        image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise InputError("not an image OpenCV can read", path)
        images.append(image)
    calibrator = CALIBRATORS.create("chessboard", **given)
    bar = ProgressBar("calibrate chessboard")
    result = calibrator.calibrate(images, _bar_progress(bar))
    bar.finish(f"RMS {result.quality.rms_px:.3f} px")
    missed = [p for p, ok in zip(args.images, result.quality.extra["found"], strict=True) if not ok]
    if missed:
        print(f"board not found in: {', '.join(missed)}")
    return _save(result, result.calibration, args.output)
