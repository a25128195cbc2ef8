"""Live labelling with no clicks, measured on the headless engine (issue 11).

1. The walker, 4 synthetic cameras at 100 Hz, free-running, no clicks: the
   labeller fits the subject's marker set (learned from the scene, as the demo
   rig does). Every camera stops for 20 frames at frame 300 (a stall). Printed:
   frame sets from the first until 95 % of the seen markers are named; after the
   stall, frame sets until they are named again; marker-frames > 30 mm; dropped.
2. Rigid bodies flying fast (cameras/rigid_bodies.py) as a scene, their marker set
   loaded, streamed over OSC to a local port: the share of frame sets with every
   body's pose, and camera frame -> OSC bundle sent latency (the frame set's
   latency: the capture thread sends the bundle before it publishes).

    python scripts/bench_live_labelling.py [--seconds 6]
"""

from __future__ import annotations

import argparse
import os
import socket
import tempfile
import time
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.fault_injection import Fault, FaultInjectingCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.rigid_bodies import flying_bodies
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.io.markerset_file import write_marker_set
from openmocap_studio.io.trc import write_trc
from openmocap_studio.pipeline.labelling.learn import learn_marker_set
from openmocap_studio.runtime.core import MocapCore

FPS = 100.0
STALL_AT, STALL_FRAMES = 300, 20


def walker(seconds: float, tmp: Path) -> None:
    scene = WalkingScene(rate_hz=FPS)
    rig = SyntheticRig.around(scene, 4)
    inner = rig.cameras(realtime=False, fps=FPS, loop=True)
    cams = [
        FaultInjectingCamera(c, [Fault("stop", at=STALL_AT, frames=STALL_FRAMES)]) for c in inner
    ]
    path = tmp / "walker.json"
    write_marker_set(learn_marker_set(scene.trajectories(300)), path)
    core = MocapCore.instance()
    try:
        core.use_cameras(cams, rig.calibration)
        core.load_marker_set(path)
        core.start()
        time.sleep(seconds)
        history = core.stage_history(seconds + 5)
        dropped = sum(
            s.dropped for s in (core.latest_camera(c) for c in core.camera_ids) if s is not None
        )
        core.stop()
    finally:
        MocapCore.reset_instance()
    shares, gross, indices = [], 0, []
    for snap in history:
        rec = snap.reconstruction
        truth = scene.positions(snap.index)
        order = [rec.names.index(n) for n in scene.names]
        err = np.linalg.norm(rec.xyz[order] - truth, axis=1)
        ok = np.isfinite(err)
        gross += int(np.sum(err[ok] > 30.0))
        shares.append(ok.mean())
        indices.append(snap.index)
    indices_a, shares_a = np.array(indices), np.array(shares)
    first = int(indices_a[np.argmax(shares_a >= 0.95)] - indices_a[0]) if len(indices_a) else -1
    after = indices_a >= STALL_AT + STALL_FRAMES
    back = (
        int(indices_a[after][np.argmax(shares_a[after] >= 0.95)] - (STALL_AT + STALL_FRAMES))
        if after.any() and (shares_a[after] >= 0.95).any()
        else None
    )
    latency = np.array([s.latency_ms for s in history])
    print(
        f"walker, 4 cameras x {FPS:.0f} Hz, no clicks: {len(history)} frame sets, "
        f"95 % named {first} frame sets after the first; {STALL_FRAMES}-frame stall at "
        f"{STALL_AT}: named again {back} frame sets after it; {gross} marker-frames > 30 mm; "
        f"{dropped} camera frames dropped; latency median {np.median(latency):.2f} ms, "
        f"p95 {np.percentile(latency, 95):.2f} ms; named share after the start "
        f"{100 * shares_a[indices_a >= indices_a[0] + 10].mean():.2f} %"
    )


def rigid_bodies(seconds: float, tmp: Path, n_bodies: int = 3) -> None:
    frames = int(seconds * FPS) + 200
    flight = flying_bodies(n_bodies, frames, FPS)
    trc = tmp / "flight.trc"
    write_trc(flight.trajectories, trc)
    ms_path = tmp / "bodies.json"
    write_marker_set(flight.marker_set, ms_path)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    port = sock.getsockname()[1]
    core = MocapCore.instance()
    packets = 0
    try:
        core.use_synthetic_rig(4, str(trc), FPS, realtime=True, labelled=False)
        core.load_marker_set(ms_path)
        core.start()
        core.start_stream(f"127.0.0.1:{port}")
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = sock.recv(65536)
                packets += data.count(b"/mocap/rigid/")
            except TimeoutError:
                pass
        history = core.stage_history(seconds + 5)
        core.stop_stream()
        core.stop()
    finally:
        MocapCore.reset_instance()
        sock.close()
    steady = [s for s in history if s.index >= history[0].index + 10] if history else []
    found = np.array([[p is not None for p in s.poses] for s in steady if s.poses], bool)
    latency = np.array([s.latency_ms for s in steady])
    share = 100 * found.all(axis=1).mean() if found.size else 0.0
    print(
        f"{n_bodies} rigid bodies, 4 cameras x {FPS:.0f} Hz: every pose found in "
        f"{share:.2f} % of {len(steady)} frame sets; {packets} /mocap/rigid messages "
        f"received; camera frame -> OSC sent latency median {np.median(latency):.2f} ms, "
        f"p95 {np.percentile(latency, 95):.2f} ms"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0)
    args = parser.parse_args()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"bench_live_labelling: {os.cpu_count()} cores, load average {load}")
    with tempfile.TemporaryDirectory() as tmp:
        walker(args.seconds, Path(tmp))
        rigid_bodies(args.seconds, Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
