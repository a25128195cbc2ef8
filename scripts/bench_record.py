"""Raw take recording speed: 4 x 640x480 at 100 Hz for 60 s with synthetic cameras.

Each camera is a thread paced at the frame rate (as a real camera delivers), and
hands every frame to a sink:

- ``recorder-pgm`` / ``recorder-png``: the studio's
  :class:`~openmocap_studio.runtime.take_recorder.TakeRecorder` (writer pool,
  binary PGM or fast PNG), exactly as the capture thread feeds it;
- ``none``: the control, cameras that hand their frames to nobody (what the
  machine's scheduling alone costs);
- ``imwrite``: the baseline, a plain ``cv2.imwrite(path, image)`` (PNG, OpenCV's
  defaults) on the camera's own thread.

A camera whose thread falls behind real time loses the frames its driver no
longer holds (``--buffers``: 1 = a frame must be taken within its own period,
4 = V4L2's queue through OpenCV), so "dropped" counts the frames never
delivered ("late") plus the frames the recorder refused (pool full).
Reported per sink: frames written per second, dropped frames, CPU (process CPU
time / wall time, in cores) and MB/s on disk.

Frames come from :class:`~openmocap_studio.cameras.synthetic.SyntheticCamera`
(the walking scene, noise sigma 2); ``--ring N`` (default 100) frames per
camera are rendered before the clock starts and cycled, so the numbers measure
recording, not rendering.

Run ``python scripts/bench_record.py [--seconds 60] [--sinks recorder-pgm,...]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.runtime.take_recorder import TakeRecorder

SINKS = ("none", "recorder-pgm", "recorder-png", "imwrite")


@dataclass
class Result:
    sink: str
    frames: int
    late: int
    refused: int
    wall_s: float
    cpu_cores: float
    mb_per_s: float

    def line(self) -> str:
        return (
            f"{self.sink:13s} {self.frames / self.wall_s:7.1f} frames/s  "
            f"{self.late + self.refused:5d} dropped ({self.late} late, {self.refused} refused)  "
            f"{self.cpu_cores:4.2f} cores CPU  "
            f"{self.mb_per_s:6.1f} MB/s"
        )


def _rings(cameras: int, width: int, height: int, ring: int) -> list[list[np.ndarray]]:
    scene = WalkingScene(rate_hz=100.0)
    rig = SyntheticRig.around(scene, cameras, width=width, height=height, seed=1)
    return [[cam.render(i) for i in range(ring)] for cam in rig.cameras(noise_sigma=2.0)]


def _run_cameras(
    rings: list[list[np.ndarray]],
    fps: float,
    seconds: float,
    deliver: Callable[[int, int, np.ndarray, float], None],
    buffers: int = 1,
) -> int:
    """Paced camera threads calling ``deliver(camera, index, image, time_s)``;
    returns the frames the cameras missed because a delivery made them late: more
    than ``buffers`` frames behind (a driver's queue of frames; 1 = every frame
    must be taken within its own period)."""
    total = round(seconds * fps)
    missed = [0] * len(rings)
    start = time.perf_counter() + 0.05
    barrier = threading.Barrier(len(rings))

    def camera(k: int) -> None:
        barrier.wait()
        index = 0
        while index < total:
            due = start + index / fps
            now = time.perf_counter()
            if due > now:
                time.sleep(due - now)
            else:
                # The frame the camera is on now; the driver holds the last
                # ``buffers`` frames, older ones were overwritten (lost).
                current = int((now - start) * fps)
                oldest = current - buffers + 1
                if oldest > index:
                    missed[k] += min(oldest, total) - index
                    index = oldest
                    if index >= total:
                        break
            deliver(k, index, rings[k][index % len(rings[k])], index / fps)
            index += 1

    threads = [threading.Thread(target=camera, args=(k,)) for k in range(len(rings))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sum(missed)


def bench_sink(
    sink: str,
    rings: list[list[np.ndarray]],
    fps: float,
    seconds: float,
    folder: Path,
    buffers: int = 1,
) -> Result:
    out = folder / sink
    ids = [f"cam{k}" for k in range(len(rings))]
    h, w = rings[0][0].shape
    cpu0, wall0 = time.process_time(), time.perf_counter()
    if sink.startswith("recorder"):
        rec = TakeRecorder(out, fps, [(c, w, h) for c in ids], image_format=sink.split("-")[1])
        missed = _run_cameras(
            rings, fps, seconds, lambda k, i, img, t: rec.add(ids[k], i, img, t), buffers
        )
        stats = rec.close()
        frames, refused, size = stats.total_frames, stats.total_dropped, stats.bytes_written
    elif sink == "none":  # the control: paced cameras alone, nothing written
        missed = _run_cameras(rings, fps, seconds, lambda k, i, img, t: None, buffers)
        frames, refused, size = len(rings) * round(seconds * fps) - missed, 0, 0
    elif sink == "imwrite":
        for c in ids:
            (out / c).mkdir(parents=True)

        def write(k: int, i: int, img: np.ndarray, t: float) -> None:
            cv2.imwrite(str(out / ids[k] / f"{i:06d}.png"), img)

        missed = _run_cameras(rings, fps, seconds, write, buffers)
        files = [f for c in ids for f in (out / c).iterdir()]
        frames, refused, size = len(files), 0, sum(f.stat().st_size for f in files)
    else:
        raise SystemExit(f"unknown sink {sink!r} (sinks: {', '.join(SINKS)})")
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    shutil.rmtree(out, ignore_errors=True)
    return Result(sink, frames, missed, refused, wall, cpu / wall, size / wall / 1e6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--cameras", type=int, default=4)
    parser.add_argument("--fps", type=float, default=100.0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--ring", type=int, default=100, help="pre-rendered frames per camera")
    parser.add_argument("--sinks", default=",".join(SINKS), help=f"comma list of {SINKS}")
    parser.add_argument("--folder", help="where to write (default: a temporary folder)")
    parser.add_argument(
        "--buffers",
        type=int,
        default=1,
        help="frames a camera's driver queues (V4L2 through OpenCV: 4); 1 = none",
    )
    args = parser.parse_args()
    # What MocapCore does while running: a camera thread waits 1 ms, not 5 ms, for
    # the GIL when it wakes for its frame.
    sys.setswitchinterval(0.001)
    rings = _rings(args.cameras, args.width, args.height, args.ring)
    expected = args.cameras * round(args.seconds * args.fps)
    print(
        f"{args.cameras} x {args.width}x{args.height} at {args.fps:g} Hz for {args.seconds:g} s "
        f"({expected} frames), {os.cpu_count()} CPUs, driver queue {args.buffers} frame(s)"
    )
    root = Path(args.folder) if args.folder else Path(tempfile.mkdtemp(prefix="bench_record_"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        for sink in args.sinks.split(","):
            result = bench_sink(sink.strip(), rings, args.fps, args.seconds, root, args.buffers)
            print(result.line(), flush=True)
    finally:
        if not args.folder:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
