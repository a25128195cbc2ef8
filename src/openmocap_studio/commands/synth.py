"""``openmocap-studio synth``: render a synthetic take with ground truth (spec §6)."""

from __future__ import annotations

import argparse
from pathlib import Path

from openmocap_studio.commands.progress import ProgressBar
from openmocap_studio.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "synth",
        help="render a synthetic take (frames, calibration, labels, ground truth)",
        description="Render TRAJECTORY (a .trc file, or a built-in scene: walking, wand, "
        "pendulum, lframe) through a rig of N cameras around the volume into OUT_TAKE: "
        "the take folder, calibration.json (the true one), labels.json (frame-0 clicks "
        "at the true projections) and ground_truth.trc.",
    )
    p.add_argument("trajectory", metavar="TRAJECTORY")
    p.add_argument("out", metavar="OUT_TAKE")
    p.add_argument("--cameras", type=int, default=4, metavar="N")
    p.add_argument("--frames", type=int, metavar="N", help="frames to render (default: all)")
    p.add_argument("--seed", type=int, default=0, metavar="S")
    p.add_argument("--noise", type=float, default=2.0, metavar="SIGMA", help="sensor noise")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--fps", type=float, help="frame rate of procedural scenes (100)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing take")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import scene_from_name_or_file
    from openmocap_studio.cameras.synth_take import render_take

    if args.cameras < 1:
        raise InputError(f"{args.cameras} cameras: need at least 1", "--cameras")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"{args.frames} frames: need at least 1", "--frames")
    if args.noise < 0:
        raise InputError(f"{args.noise} is negative", "--noise")
    if args.width < 16 or args.height < 16:
        raise InputError(f"{args.width}x{args.height} is too small", "--width/--height")
    out = Path(args.out)
    if not out.parent.is_dir():
        raise InputError(f"folder {out.parent} does not exist", out)
    scene = scene_from_name_or_file(args.trajectory, rate_hz=args.fps, seed=args.seed)
    rig = SyntheticRig.around(
        scene, args.cameras, width=args.width, height=args.height, seed=args.seed
    )
    bar = None if args.quiet else ProgressBar("synth")
    result = render_take(
        scene,
        rig,
        out,
        frames=args.frames,
        noise_sigma=args.noise,
        seed=args.seed,
        progress=bar,
        overwrite=args.overwrite,
    )
    if bar is not None:
        bar.finish(f"{args.cameras} cameras")
    print(result.take_dir if hasattr(result, "take_dir") else out)
    return 0
