"""Camera nodes on this machine (loopback): what the hub records and sustains.

Modes (each prints its numbers; docs/benchmarks.md quotes them):

- ``take``: a rendered 4-camera walking take at 100 Hz is replayed by four node
  processes (``openmocap-studio node --take DIR --id camK``) in real time to a
  headless hub in this process; the hub's TRC is compared with ``process`` on the
  same take (frames, marker cells filled, largest difference), with the camera
  frames dropped and the latency: node exposure → hub (the network's share) and
  hub frame → 3D, medians and p95.
- ``synthetic``: N node processes (default 8), each one camera of the built-in
  synthetic rig at 100 Hz, for S seconds: what the hub sustains (frame sets per
  second, camera frames dropped by the nodes and the hub, overloaded share), POI
  messages and bytes per second per node.
- ``faults``: 4 synthetic nodes; one is killed after 3 s and started again 2 s
  later, then the hub is restarted (the nodes reconnect by themselves): frames
  the others lost, the killed node shown lost and used again.

Usage::

    python scripts/bench_nodes.py [take|synthetic|faults|all] [--nodes 8] [--seconds 10]
        [--frames 1000] [--fps 100] [--burn]

``--burn`` runs a second process burning one core throughout (headroom).
"""

from __future__ import annotations

import argparse
import multiprocessing
import socket
import subprocess
import sys
import tempfile
import time
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path

import numpy as np

from openmocap_studio.io.calibration_file import read_calibration, write_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.trc import read_trc
from openmocap_studio.runtime.core import MocapCore
from openmocap_studio.runtime.scripted_capture import ScriptedCapture

CLI = [sys.executable, "-m", "openmocap_studio.cli"]


def free_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def start_capture(capture: ScriptedCapture) -> None:
    """Arm the recording. A hub so busy that its capture thread does not take the
    command in time (every node process starting at once on 2 cores) ends the
    bench saying so, not with a traceback."""
    try:
        capture.start()
    except FutureTimeout:
        raise SystemExit(
            "bench: the hub's capture thread did not take start_recording in time "
            "(the machine is overloaded); no numbers"
        ) from None


def _burn(stop) -> None:  # pragma: no cover - a busy loop in another process
    x = 0
    while not stop.is_set():
        x += 1


def start_node(address: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, "node", "--hub", address, "-q", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def percentile(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def hub_latencies(core: MocapCore) -> tuple[list[float], list[float]]:
    """(hub frame → 3D ms per frame set, exposure → hub ms per node frame)."""
    hub_ms = [fs.latency_ms for fs in core.stage_history(3600.0)]
    transport = [1e3 * t for stats in core.node_stats().values() for t in stats.transport_s]
    return hub_ms, transport


# ---------------------------------------------------------------------- take
def run_take(frames: int, work: Path, image_format: str = "png") -> None:
    take = work / "take"
    if image_format == "png":
        subprocess.run(
            [*CLI, "synth", "walking", str(take), "--cameras", "4", "--frames", str(frames),
             "--fps", "100", "-q"], check=True, capture_output=True,
        )  # fmt: skip
    else:  # binary PGM (what a live recorder may write): no PNG decoding at the nodes
        from openmocap_studio.cameras.rig import SyntheticRig
        from openmocap_studio.cameras.scenes import scene_from_name_or_file
        from openmocap_studio.cameras.synth_take import render_take

        scene = scene_from_name_or_file("walking", rate_hz=100.0, seed=0)
        rig = SyntheticRig.around(scene, 4, seed=0)
        render_take(scene, rig, take, frames=frames, noise_sigma=2.0, image_format="pgm")
    ref = work / "process.trc"
    subprocess.run(
        [*CLI, "process", str(take), "--calibration", str(take / "calibration.json"),
         "--labels", str(take / "labels.json"), "-o", str(ref), "-q"],
        check=True, capture_output=True,
    )  # fmt: skip
    address = free_address()
    core = MocapCore.instance()
    try:
        calibration = read_calibration(take / "calibration.json")
        core.use_hub(address, calibration, labels=read_labels(take / "labels.json"))
        out = work / "hub.trc"
        capture = ScriptedCapture(core, output=out)
        start_capture(capture)
        core.start()
        nodes = [start_node(address, "--take", str(take), "--id", c) for c in calibration.ids]
        while not capture.poll(progress=open("/dev/null", "w")):  # noqa: SIM115
            time.sleep(0.05)
        hub_ms, transport = hub_latencies(core)
        stats = core.node_stats()
        summary = capture.finish()
    finally:
        MocapCore.reset_instance()
    for node in nodes:
        node.wait(timeout=30)
    a, b = read_trc(ref), read_trc(out)
    n = min(len(a.xyz), len(b.xyz))
    fa, fb = np.isfinite(a.xyz[:n]), np.isfinite(b.xyz[:n])
    both = fa & fb
    diff = float(np.abs(a.xyz[:n][both] - b.xyz[:n][both]).max()) if both.any() else float("nan")
    same_rows = int(np.all((fa == fb).reshape(n, -1), axis=1).sum())
    print(
        f"take: 4 nodes x 100 Hz replaying {frames} {image_format.upper()} frames -> headless hub"
    )
    print(f"  hub summary: {summary.line}  (overloaded share {summary.overloaded_share})")
    print(f"  TRC frames: process {len(a.xyz)} (first {a.first_frame}), hub {len(b.xyz)} "
          f"(first {b.first_frame}); names equal: {a.names == b.names}")  # fmt: skip
    print(f"  marker cells filled: process {fa.mean():.4f}, hub {fb.mean():.4f}; rows with "
          f"the same cells {same_rows}/{n}; largest difference {diff:.6f} mm")  # fmt: skip
    print(f"  latency ms: exposure->hub median {percentile(transport, 50):.2f} p95 "
          f"{percentile(transport, 95):.2f}; hub frame->3D median {percentile(hub_ms, 50):.2f} "
          f"p95 {percentile(hub_ms, 95):.2f}; sum of medians "
          f"{percentile(transport, 50) + percentile(hub_ms, 50):.2f}")  # fmt: skip
    for cid, s in stats.items():
        print(f"  {cid}: {s.frames} frames, node dropped {s.node_dropped}, hub dropped "
              f"{s.hub_dropped}")  # fmt: skip


# ----------------------------------------------------------------- synthetic
def synthetic_rig(n: int, fps: float, work: Path):
    """The synthetic rig the nodes film (commands/node.py): its calibration and the
    true clicks at frame 0."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import scene_from_name_or_file
    from openmocap_studio.cameras.synth_take import initial_labels

    scene = scene_from_name_or_file("walking", rate_hz=fps, seed=0)
    rig = SyntheticRig.around(scene, n, width=640, height=480, seed=0)
    path = work / f"synthetic{n}.json"
    write_calibration(rig.calibration, path)
    labels = initial_labels(rig.cameras(noise_sigma=2.0, seed=0, fps=fps), 0)
    return read_calibration(path), labels


def synthetic_node(address: str, n: int, fps: float, cam_id: str) -> subprocess.Popen:
    return start_node(
        address, "--camera", "synthetic", "--cameras", str(n), "--fps", f"{fps:g}", "--id", cam_id
    )


def wait_for_frames(core: MocapCore, at_least: int = 1, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not all(
        s.frames >= at_least for s in core.node_stats().values()
    ):
        time.sleep(0.05)


def run_synthetic(n: int, fps: float, seconds: float, work: Path) -> None:
    calibration, labels = synthetic_rig(n, fps, work)
    address = free_address()
    core = MocapCore.instance()
    nodes: list[subprocess.Popen] = []
    try:
        core.use_hub(address, calibration, labels=labels, fps=fps)
        out = work / f"synthetic{n}.trc"
        capture = ScriptedCapture(core, output=out, duration_s=seconds)
        nodes = [synthetic_node(address, n, fps, c) for c in calibration.ids]
        core.start()
        wait_for_frames(core)  # record from the moment every node delivers
        start_capture(capture)
        t0 = time.monotonic()
        while not capture.poll(progress=open("/dev/null", "w")):  # noqa: SIM115
            time.sleep(0.05)
        wall = time.monotonic() - t0
        stats = core.node_stats()
        hub_ms, transport = hub_latencies(core)
        summary = capture.finish()
    finally:
        MocapCore.reset_instance()
        for node in nodes:
            node.terminate()
        for node in nodes:
            node.wait(timeout=10)
    print(f"synthetic: {n} nodes x {fps:g} Hz, {seconds:g} s recorded ({wall:.1f} s wall)")
    print(f"  hub summary: {summary.line}  (overloaded share {summary.overloaded_share})")
    print(f"  latency ms: exposure->hub median {percentile(transport, 50):.2f}; hub frame->3D "
          f"median {percentile(hub_ms, 50):.2f} p95 {percentile(hub_ms, 95):.2f}")  # fmt: skip
    for cid, s in stats.items():
        print(f"  {cid}: {s.messages_per_s:.0f} msg/s, {s.bytes_per_s / 1e3:.1f} kB/s, "
              f"node dropped {s.node_dropped}, hub dropped {s.hub_dropped}")  # fmt: skip


# -------------------------------------------------------------------- faults
def run_faults(fps: float, work: Path) -> None:
    n = 4
    calibration, labels = synthetic_rig(n, fps, work)
    address = free_address()
    nodes = {c: synthetic_node(address, n, fps, c) for c in calibration.ids}
    others = [c for c in calibration.ids if c != "cam2"]
    core = MocapCore.instance()

    def dropped() -> dict[str, int]:
        return {c: core.latest_camera(c).dropped for c in others}

    def lost_since(before: dict[str, int]) -> dict[str, int]:
        now = dropped()
        return {c: now[c] - before[c] for c in others}

    try:
        core.use_hub(address, calibration, labels=labels, fps=fps)
        core.start()
        wait_for_frames(core)
        time.sleep(2.0)
        steady = dropped()
        time.sleep(6.0)  # as long as the fault below: what the machine loses anyway
        steady_loss = lost_since(steady)
        before = dropped()
        nodes["cam2"].kill()
        time.sleep(2.0)
        lost = core.latest_camera("cam2").status
        frames_down = core.node_stats()["cam2"].frames
        nodes["cam2"] = synthetic_node(address, n, fps, "cam2")
        time.sleep(4.0)
        back = core.latest_camera("cam2").status
        used = core.node_stats()["cam2"].frames - frames_down
        fault_loss = lost_since(before)
        in_sets = sum("cam2" in fs.cameras for fs in core.stage_history(2.0))
        total_sets = len(core.stage_history(2.0))
    finally:
        MocapCore.reset_instance()
    print(f"faults: 4 synthetic nodes x {fps:g} Hz; cam2 killed for 2 s, then started again")
    print(f"  cam2 while killed: {lost}; after restart: {back}, {used} of its frames received, "
          f"in {in_sets} of the last {total_sets} frame sets")  # fmt: skip
    print(f"  frames the others lost over the 6 s of the fault: {fault_loss} "
          f"(over 6 s before it, with no fault: {steady_loss})")  # fmt: skip
    # The hub restarted: the nodes reconnect by themselves.
    core = MocapCore.instance()
    try:
        core.use_hub(address, calibration, labels=labels, fps=fps)
        core.start()
        wait_for_frames(core, at_least=50, timeout_s=20.0)
        reconnected = {c: s.frames for c, s in core.node_stats().items()}
    finally:
        MocapCore.reset_instance()
        for p in nodes.values():
            p.terminate()
        for p in nodes.values():
            p.wait(timeout=10)
    print(f"  hub restarted: frames from each node since {reconnected}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "mode", nargs="?", default="all", choices=("take", "synthetic", "faults", "all")
    )
    ap.add_argument("--nodes", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--fps", type=float, default=100.0, help="synthetic nodes' rate")
    ap.add_argument("--format", choices=("png", "pgm"), default="png", help="the take's frames")
    ap.add_argument("--burn", action="store_true", help="a second process burns one core")
    args = ap.parse_args(argv)
    stop = multiprocessing.Event()
    burner = None
    if args.burn:
        burner = multiprocessing.Process(target=_burn, args=(stop,), daemon=True)
        burner.start()
        print("(a second process burns one core)")
    try:
        with tempfile.TemporaryDirectory(prefix="bench_nodes_") as tmp:
            work = Path(tmp)
            if args.mode in ("take", "all"):
                run_take(args.frames, work, args.format)
            if args.mode in ("synthetic", "all"):
                run_synthetic(args.nodes, args.fps, args.seconds, work)
            if args.mode in ("faults", "all"):
                run_faults(args.fps, work)
    finally:
        stop.set()
        if burner is not None:
            burner.join(timeout=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
