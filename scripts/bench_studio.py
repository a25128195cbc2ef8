"""Bench the studio's runtime: a 4-camera synthetic rig at 100 Hz, free-running.

Prints frames produced vs processed (target 0 dropped), camera-frame-to-3D
latency median / p95 (target median <= 5 ms), the per-stage times (paper
Figure 13) and, with ``--gui``, the main window's display fps (under Xvfb).

    python scripts/bench_studio.py [--seconds 30] [--cameras 4] [--fps 100] [--gui]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure(core, seconds: float, poll=None) -> dict[str, float]:
    """Run the started core for ``seconds``; collect every frame set (polling the
    latest slot, as the GUI does) and the cameras' counters."""
    start = time.perf_counter()
    seen: dict[int, object] = {}
    while time.perf_counter() - start < seconds:
        fs = core.latest_frame_set()
        if fs is not None:
            seen.setdefault(fs.index, fs)
        for s in core.stage_history(1.0):
            seen.setdefault(s.index, s)
        if poll is not None:
            poll()
        time.sleep(0.05)
    elapsed = time.perf_counter() - start
    snaps = [core.latest_camera(c) for c in core.camera_ids]
    sets = [seen[k] for k in sorted(seen)]
    lat = np.array([s.latency_ms for s in sets])
    stage = {k: float(np.median([s.stage_ms[k] for s in sets])) for k in sets[0].stage_ms}
    produced = max(s.index for s in snaps) + 1
    return {
        "elapsed_s": elapsed,
        "produced": produced,
        "processed": len(sets),
        "dropped": sum(s.dropped for s in snaps),
        "camera_fps": float(np.mean([s.fps for s in snaps])),
        "latency_median_ms": float(np.median(lat)),
        "latency_p95_ms": float(np.percentile(lat, 95)),
        "camera_latency_ms": float(np.mean([s.latency_ms for s in snaps])),
        **{f"{k}_ms": v for k, v in stage.items()},
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--cameras", type=int, default=4)
    p.add_argument("--fps", type=float, default=100.0)
    p.add_argument("--gui", action="store_true", help="also measure the main window's fps")
    args = p.parse_args()

    from openmocap_studio.runtime.core import MocapCore

    core = MocapCore.instance()
    core.use_synthetic_rig(args.cameras, "walking", args.fps, realtime=True)
    app = window = None
    poll = None
    if args.gui:
        from PySide6.QtWidgets import QApplication

        app = QApplication.instance() or QApplication([])
        try:
            from openmocap_studio.gui.main_window import MainWindow
        except ImportError as exc:
            print(f"--gui: no gui.main_window.MainWindow yet ({exc})")
        else:
            window = MainWindow(core=core)
            window.show()
        poll = app.processEvents
    core.start()
    time.sleep(1.0)  # settle (first frames, JIT)
    r = measure(core, args.seconds, poll)
    display = getattr(window, "display_fps", None) if window is not None else None
    core.stop()
    MocapCore.reset_instance()
    rows = [
        ("cameras x rate", f"{args.cameras} x {args.fps:g} Hz for {r['elapsed_s']:.1f} s"),
        ("frames produced (per camera)", f"{r['produced']:.0f}"),
        ("frame sets processed", f"{r['processed']:.0f}"),
        ("frames dropped (all cameras)", f"{r['dropped']:.0f}"),
        ("measured camera fps", f"{r['camera_fps']:.1f}"),
        ("frame -> 3D latency median", f"{r['latency_median_ms']:.2f} ms"),
        ("frame -> 3D latency p95", f"{r['latency_p95_ms']:.2f} ms"),
        ("frame -> 2D latency (camera)", f"{r['camera_latency_ms']:.2f} ms"),
        *[(f"stage {k[:-3]} (median)", f"{r[k]:.3f} ms") for k in r if k.endswith("_ms")
          and k.split("_")[0] in ("detect", "track", "reconstruct", "write")],
    ]  # fmt: skip
    if args.gui:
        rows.append(("display fps", f"{display:.1f}" if display is not None else "n/a"))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
