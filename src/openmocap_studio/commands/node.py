"""``openmocap-studio node``: one camera node, sending POIs to the hub (spec §6, docs/nodes.md).

    openmocap-studio node --hub ADDR (--camera SOURCE | --take DIR) [--id CAM_ID]
            [--keys DIR] [--cameras N] [--fps F] [DETECTOR OPTIONS]

SOURCE: an OpenCV index (``0``) or ``/dev/videoN``, ``ps3eye:N``, or
``synthetic`` (camera ``--id`` of the built-in rig of ``--cameras`` N, the one
``openmocap-studio --synthetic`` films). ``--take DIR --id CAM`` replays that
camera of a take in real time, with the take's frame numbers, then exits 0.
Progress goes to stderr; the one summary line at the end to stdout.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from openmocap_studio.commands.params_options import (
    DEFAULT_DETECTOR,
    add_detector_options,
    detector_for_take,
    detector_from_args,
)
from openmocap_studio.errors import InputError

_V4L2 = re.compile(r"^/dev/video(\d+)$")
_PS3EYE = re.compile(r"^ps3eye:(\d+)$", re.IGNORECASE)
SOURCES = "an OpenCV index (0), /dev/videoN, ps3eye:N or synthetic"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "node",
        help="a camera node: detect POIs where the camera is, send them to the hub",
        description="Read one camera (or replay one camera of a take), detect its POIs and "
        "send them, not the images, to the hub at ADDR (the studio run with --hub ADDR). "
        "Frames are paced by the hub's trigger; a small preview goes a few times a second. "
        "ZeroMQ reconnects by itself when the hub restarts.",
    )
    p.add_argument("--hub", required=True, metavar="ADDR", help="the hub: tcp://HOST:PORT")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", metavar="SOURCE", help=SOURCES)
    src.add_argument("--take", metavar="DIR", help="replay one camera of this take in real time")
    p.add_argument(
        "--id",
        metavar="CAM_ID",
        help="camera id: the take's camera, the synthetic rig's (cam0), or the name a live "
        "camera gets (a calibration's id)",
    )
    p.add_argument("--keys", metavar="DIR", help="CURVE keys of `openmocap-studio keys DIR`")
    p.add_argument("--cameras", type=int, metavar="N", help="cameras of the synthetic rig (4)")
    p.add_argument(
        "--fps", type=float, metavar="F", help="synthetic rate (100), or the rate asked of a camera"
    )
    add_detector_options(p.add_argument_group("detector options (spec §6)"))
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)
    return p


# ------------------------------------------------------------------ sources
def _take_camera(args: argparse.Namespace) -> tuple[Any, Any, str]:
    """``(ReplayCamera, detector settings, source text)`` for ``--take DIR [--id]``."""
    from openmocap_studio.cameras.replay import ReplayCamera
    from openmocap_studio.io.take import read_take
    from openmocap_studio.pipeline.runner import PipelineSettings

    take = read_take(args.take)
    cam_id = args.id
    if cam_id is None:
        if len(take.ids) != 1:
            raise InputError(f"which camera of the take? ({', '.join(take.ids)})", "--id")
        cam_id = take.ids[0]
    if cam_id not in take.ids:
        raise InputError(f"no camera {cam_id!r} in the take ({', '.join(take.ids)})", "--id")
    name, params, per_camera = detector_for_take(args, take)
    settings = PipelineSettings(
        detector=name, detector_params=params, camera_detector_params=per_camera
    )
    camera = ReplayCamera(take, cam_id, on_damaged=_warn_damaged)
    return camera, settings, f"take {take.json_path.parent} ({cam_id})"


def _warn_damaged(error: Any) -> None:
    print(error.warning, file=sys.stderr, flush=True)


def _synthetic_camera(args: argparse.Namespace) -> tuple[Any, str]:
    """Camera ``--id`` of the studio's default synthetic rig (runtime/core/sources.py
    ``use_synthetic_rig``: the walker, 640x480, seed 0), rendering frame k on demand."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import scene_from_name_or_file

    n = 4 if args.cameras is None else args.cameras
    if n < 1:
        raise InputError(f"{n} cameras: need at least 1", "--cameras")
    fps = 100.0 if args.fps is None else args.fps
    scene = scene_from_name_or_file("walking", rate_hz=fps, seed=0)
    rig = SyntheticRig.around(scene, n, width=640, height=480, seed=0)
    cameras = {c.camera_id: c for c in rig.cameras(noise_sigma=2.0, seed=0, fps=fps, loop=True)}
    cam_id = args.id or "cam0"
    if cam_id not in cameras:
        raise InputError(
            f"no camera {cam_id!r} in the synthetic rig of {n} ({', '.join(cameras)})", "--id"
        )
    return cameras[cam_id], f"synthetic rig of {n} ({cam_id})"


def _live_camera(args: argparse.Namespace) -> tuple[Any, str]:
    """An OpenCV/V4L2 device or a PS3 Eye (cameras/discovery.py open_camera)."""
    from openmocap_studio.cameras.discovery import CameraInfo, open_camera

    text = args.camera.strip()
    settings: dict[str, Any] = {"camera_id": args.id} if args.id else {}
    if args.fps is not None:
        settings["fps"] = args.fps
    if text.isdigit():
        info = CameraInfo("opencv", int(text), f"camera {text}")
    elif m := _V4L2.match(text):
        info = CameraInfo("opencv", int(m[1]), text, path=text)
    elif m := _PS3EYE.match(text):
        info = CameraInfo("ps3eye", int(m[1]), f"PS3 Eye #{m[1]}")
    else:
        raise InputError(f"{text!r} is not a camera: use {SOURCES}", "--camera")
    try:
        return open_camera(info, **settings), text
    except InputError as exc:
        raise InputError(exc.problem, "--camera") from None


def _camera_and_settings(args: argparse.Namespace) -> tuple[Any, Any, str]:
    from openmocap_studio.pipeline.runner import PipelineSettings

    if args.take is not None:
        if args.cameras is not None:
            raise InputError("is for the synthetic rig, not a take", "--cameras")
        return _take_camera(args)
    if args.cameras is not None and args.camera.strip().lower() != "synthetic":
        raise InputError("is for --camera synthetic", "--cameras")
    if args.fps is not None and not args.fps > 0:
        raise InputError(f"{args.fps} is not a positive rate", "--fps")
    if args.camera.strip().lower() == "synthetic":
        camera, text = _synthetic_camera(args)
    else:
        camera, text = _live_camera(args)
    name, params = detector_from_args(args)
    return camera, PipelineSettings(detector=name or DEFAULT_DETECTOR, detector_params=params), text


# ------------------------------------------------------------------ run
def run(args: argparse.Namespace) -> int:
    from openmocap_studio.cameras.base import CameraError
    from openmocap_studio.runtime.node import NodeRunner, check_hub_address, make_node_detector

    hub = check_hub_address(args.hub)
    keys = None
    if args.keys is not None:
        from openmocap_studio.commands.keys import load_node_keys

        keys = load_node_keys(args.keys)
    camera, settings, source = _camera_and_settings(args)
    try:
        w, h = camera.resolution  # a live camera opens here: a missing one is bad input
    except CameraError as exc:
        raise InputError(str(exc), "--camera") from None
    log = (lambda line: None) if args.quiet else _stderr
    detector = make_node_detector(camera, settings)
    if getattr(detector, "auto_choice", None) is not None:  # chosen from a take's frames
        log(f"node {camera.camera_id}: detector {detector.tuning_summary}")
    detector.warm_up(w, h)  # compile before the first frame is due, not on it
    runner = NodeRunner(camera, detector, hub, keys=keys, source=source, log=log)
    try:
        runner.run()
    except KeyboardInterrupt:
        _summary(runner, sys.stderr)
        raise
    _summary(runner, sys.stdout)
    return 0


def _summary(runner: Any, stream: Any) -> None:
    st = runner.stats
    print(
        f"{st.frames_sent} frames sent, {st.node_dropped} dropped, {st.bytes_sent} bytes",
        file=stream,
        flush=True,
    )


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
