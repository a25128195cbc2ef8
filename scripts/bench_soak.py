"""Soak test of the live capture: a synthetic rig recorded headless for a long time.

    python scripts/bench_soak.py [--minutes 30] [--cameras 4] [--fps 100] [--out DIR]

Prints, every minute and at the end: frame sets processed, camera frames
dropped (and the share), the process's resident memory (RSS) and its growth
since the end of the first minute (the warm-up: first frames, compiled kernels,
caches), and the TRC rows written. Targets (issue 9): 0 dropped, RSS growth
≤ 5 % over 30 min at 4 cameras x 100 Hz.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except OSError:
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--cameras", type=int, default=4)
    p.add_argument("--fps", type=float, default=100.0)
    p.add_argument("--out", type=Path, default=None, help="folder for the TRC (temporary)")
    args = p.parse_args()

    from openmocap_studio.runtime.core import MocapCore

    out_dir = args.out or Path(tempfile.mkdtemp(prefix="soak-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    trc = out_dir / "soak.trc"
    core = MocapCore.instance()
    core.use_synthetic_rig(args.cameras, "walking", args.fps, realtime=True)
    core.start_recording(trc)
    core.start()
    start = time.monotonic()
    end = start + 60.0 * args.minutes
    base_rss: float | None = None
    next_report = start + 60.0
    print(f"soak: {args.cameras} cameras x {args.fps:g} Hz for {args.minutes:g} min -> {trc}")
    print(f"{'min':>5} {'frame sets':>10} {'dropped':>8} {'share':>7} {'RSS MB':>8} {'growth':>7}")

    def report() -> None:
        minutes = (time.monotonic() - start) / 60.0
        rss = rss_mb()
        growth = 100.0 * (rss / base_rss - 1.0) if base_rss else 0.0
        print(
            f"{minutes:5.1f} {core.frame_sets_processed:>10d} {core.dropped_frames:>8d} "
            f"{100 * core.dropped_share:6.2f}% {rss:8.1f} {growth:6.2f}%",
            flush=True,
        )

    while time.monotonic() < end:
        time.sleep(1.0)
        if time.monotonic() >= next_report:
            if base_rss is None:
                base_rss = rss_mb()  # after the first minute: warm-up done
            report()
            next_report += 60.0
    report()
    rows = core.recorded_frames
    core.stop_recording()
    core.stop()
    MocapCore.reset_instance()
    print(f"TRC rows written: {rows} ({trc})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
