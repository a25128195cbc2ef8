"""Bench the studio's live capture: a synthetic rig (4 cameras at 100 Hz by default,
free-running, labelled at frame 0) in the three modes the project needs.

    python scripts/bench_studio.py --mode headless|window|slow-gui|all
        [--seconds 60] [--cameras 4] [--fps 100] [--burn] [--no-offline] [--json OUT]
        [--engine process|thread]

Modes:
    headless   the core alone, no Qt application (the main thread sleeps).
    window     the real MainWindow under Xvfb (started through ``xvfb-run`` when
               there is no DISPLAY) on a real Qt event loop (``app.exec()``, stopped
               by a QTimer after the run), as ``openmocap-studio`` runs it (garbage
               collected on the GUI thread every 2 s).
    slow-gui   the window plus a deliberately slow slot: every 100 ms a QTimer runs
               50 ms of pure-Python busy work on the GUI thread.
    all        the three in sequence, each in a fresh interpreter, one table.
    idle       the window (engine in its own process) on a rendered take played
               to its end, then left alone: CPU of the window's and the engine's
               processes over ``--seconds`` (target: <= 5 % of one core).

The window modes run the capture engine as the studio does: in a process of its
own (``--engine process``, runtime/remote_core.py; the window reads the engine's
published snapshots); ``--engine thread`` runs it in the window's process (the
design before, for comparison). CPU is the window's process plus the engine's.

``--burn`` starts a second process that burns one core for the whole run (and
stops it after): the studio on a machine that does something else too.

Printed per mode, next to the targets: camera frames produced per camera, frame
sets processed, camera frames dropped (and their share), camera fps, camera-frame
→ 3D latency median and p95 (over every frame set of the run, taken from the
capture thread's frame-set callback, so none is missed), the display's frames
drawn per second (window modes), the process's CPU, and the share of TRC marker
cells filled: a TRC is recorded during the run (``core.start_recording``) and
compared with the offline pipeline (``MocapPipeline``, what ``openmocap-studio
process`` runs) on the very same frames: the synthetic cameras render frame ``i``
identically every time, so the offline run re-renders frames 0..last and needs no
raw take on disk (``--no-offline`` skips it).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path
from typing import Any

import numpy as np

MODES = ("headless", "window", "slow-gui")
WINDOW_MODES = ("window", "slow-gui")
XVFB_SCREEN = "-screen 0 1600x1000x24"
#: Seconds to wait for the first frame set (numba compiles on the first frames).
FIRST_FRAME_TIMEOUT_S = 120.0
SETTLE_S = 1.5
SLOW_SLOT_PERIOD_MS = 100
SLOW_SLOT_BUSY_S = 0.050
#: Targets: (key, text, check(value) -> bool).
TARGETS = {
    "dropped": ("0", lambda v: v == 0),
    "latency_median_ms": ("<= 5 ms", lambda v: v <= 5.0),
    "latency_p95_ms": ("<= 20 ms", lambda v: v <= 20.0),
    "trc_vs_offline": (">= 99 %", lambda v: v >= 0.99),
    "display_fps": (">= 30", lambda v: v >= 30.0),
}


# ------------------------------------------------------------------ measuring
#: Another process whose CPU counts as this run's (the engine process), or None.
ENGINE_PID: int | None = None


def _cpu_s() -> float:
    """User + system CPU seconds of this process (all its threads) and of the
    engine process when there is one."""
    t = os.times()
    total = t.user + t.system
    if ENGINE_PID is not None:
        try:
            fields = Path(f"/proc/{ENGINE_PID}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            pass
    return total


class FrameSets:
    """Every frame set the capture publishes while :attr:`active`: the capture
    thread's callback when the core has one (none is missed), else the core's
    ``stage_history`` polled by :meth:`poll` (deduplicated by index)."""

    def __init__(self, core: Any) -> None:
        self.core = core
        self.active = False
        self.sets: dict[int, Any] = {}
        self.hooked = False
        original = getattr(core, "_on_frame_set", None)
        if callable(original):

            def hook(snap: Any) -> None:
                if self.active:
                    self.sets[snap.index] = snap  # dict assignment: atomic under the GIL
                original(snap)

            core._on_frame_set = hook  # read by core.start() for the CaptureController
            self.hooked = True

    def poll(self) -> None:
        if self.hooked or not self.active:
            return
        for snap in self.core.stage_history(10.0):
            self.sets.setdefault(snap.index, snap)


class Measurement:
    """One run of the started core: :meth:`ready` once frames flow, then
    :meth:`begin` ... :meth:`finish` bracket the measured time (every frame set,
    the cameras' counters, the CPU, and a TRC recorded over exactly that time)."""

    def __init__(self, core: Any, sets: FrameSets, trc_path: Path | None) -> None:
        self.core, self.sets, self.trc_path = core, sets, trc_path
        self.ids = list(core.camera_ids)

    def ready(self) -> bool:
        core = self.core
        return core.latest_frame_set() is not None and all(
            core.latest_camera(c) is not None for c in self.ids
        )

    def begin(self) -> None:
        self.first = {c: self.core.latest_camera(c) for c in self.ids}
        self.recording_error: str | None = None
        self.sets.active = True  # before the recording: its first rows are collected too
        if self.trc_path is not None:
            try:
                self.core.start_recording(self.trc_path, ["trc"])
            except FutureTimeout:
                # The capture thread is so far behind that it did not take the
                # command in time: measured without a TRC (and said so).
                self.recording_error = "the capture thread did not take start_recording in time"
                self.trc_path = None
        self.cpu0, self.t0 = _cpu_s(), time.perf_counter()

    def finish(self) -> dict[str, Any]:
        core, ids, first = self.core, self.ids, self.first
        elapsed = time.perf_counter() - self.t0
        cpu = _cpu_s() - self.cpu0
        self.sets.poll()
        self.sets.active = False
        last = {c: core.latest_camera(c) for c in ids}
        if self.trc_path is not None:
            try:
                core.stop_recording()
            except FutureTimeout:
                self.recording_error = "the capture thread did not take stop_recording in time"
        produced = {c: last[c].index - first[c].index for c in ids}
        dropped = sum(last[c].dropped - first[c].dropped for c in ids)
        lo = min(s.index for s in first.values())
        hi = max(s.index for s in last.values())
        sets = self.sets.sets
        window = [sets[k] for k in sorted(sets) if lo < k <= hi]
        lat = np.array([s.latency_ms for s in window], np.float64)
        stages = sorted({k for s in window for k in s.stage_ms})
        total_frames = sum(produced.values())
        nan = float("nan")
        return {
            "cameras": len(ids),
            "elapsed_s": elapsed,
            "produced_per_camera": total_frames / len(ids),
            "expected_per_camera": elapsed * float(core.fps or 0.0),
            "frame_sets": len(window),
            "dropped": int(dropped),
            # Of the frames due in the run (a camera that fell behind its clock
            # delivered fewer: its index span is not the frames it owed).
            "dropped_share": dropped
            / max(total_frames, elapsed * float(core.fps or 0.0) * len(ids), 1),
            "camera_fps": float(np.mean([produced[c] / elapsed for c in ids])),
            "camera_fps_reported": float(np.mean([last[c].fps for c in ids])),
            "latency_median_ms": float(np.median(lat)) if len(lat) else nan,
            "latency_p95_ms": float(np.percentile(lat, 95)) if len(lat) else nan,
            "latency_max_ms": float(lat.max()) if len(lat) else nan,
            "cpu_cores": cpu / elapsed,
            "collected_by": "frame-set callback" if self.sets.hooked else "stage_history polls",
            "recording_error": self.recording_error,
            **{
                f"stage_{k}_ms": float(np.median([s.stage_ms.get(k, 0.0) for s in window]))
                for k in stages
            },
            "_window": window,
            "_all_sets": [sets[k] for k in sorted(sets)],
        }


def measure_headless(core: Any, seconds: float, m: Measurement) -> dict[str, Any]:
    """The main thread only sleeps (and polls the history when there is no callback)."""
    deadline = time.perf_counter() + FIRST_FRAME_TIMEOUT_S
    while not m.ready():
        if time.perf_counter() > deadline:
            raise SystemExit("bench: no frame set within the first-frame timeout")
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    m.begin()
    end = time.perf_counter() + seconds
    while (left := end - time.perf_counter()) > 0:
        time.sleep(min(0.5, left))
        m.sets.poll()
    return m.finish()


def measure_window(
    app: Any, window: Any, seconds: float, m: Measurement, slow: bool
) -> dict[str, Any]:
    """One real event loop (``app.exec()``) for the whole run; QTimers wait for the
    first frames, start the measurement and end the loop after ``seconds``."""
    from PySide6.QtCore import Qt, QTimer

    result: dict[str, Any] = {}
    drawn: dict[str, int] = {}
    timers: list[QTimer] = []

    def timer(ms: int, slot: Callable[[], None], single: bool, name: str) -> QTimer:
        t = QTimer()
        t.setObjectName(name)
        t.setTimerType(Qt.TimerType.PreciseTimer)  # a coarse one may end the run 5 % early
        t.setSingleShot(single)
        t.timeout.connect(slot)
        t.start(ms)
        timers.append(t)
        return t

    def give_up() -> None:
        result["error"] = "no frame set within the first-frame timeout"
        app.exit(1)

    def check_ready() -> None:
        if m.ready():
            ready_timer.stop()
            deadline.stop()
            timer(round(SETTLE_S * 1000), start, True, "settle")

    def start() -> None:
        m.begin()
        drawn["frames"], drawn["ticks"] = window.frames_drawn, window.ticks
        if slow:  # 50 ms of pure Python on the GUI thread every 100 ms
            timer(SLOW_SLOT_PERIOD_MS, lambda: _busy(SLOW_SLOT_BUSY_S), False, "slowSlot")
        timer(500, m.sets.poll, False, "historyPoll")
        timer(round(seconds * 1000), stop, True, "runEnd")

    def stop() -> None:
        frames, ticks = window.frames_drawn, window.ticks
        result.update(m.finish())
        result["display_fps"] = (frames - drawn["frames"]) / result["elapsed_s"]
        result["display_ticks_per_s"] = (ticks - drawn["ticks"]) / result["elapsed_s"]
        result["display_hz"] = window.display_hz
        app.exit(0)  # not quit(): in Qt 6 that closes the windows (and stops the core)

    ready_timer = timer(50, check_ready, False, "ready")
    deadline = timer(round(FIRST_FRAME_TIMEOUT_S * 1000), give_up, True, "firstFrameTimeout")
    app.exec()
    for t in timers:
        t.stop()
    if "error" in result:
        raise SystemExit(f"bench: {result['error']}")
    return result


# -------------------------------------------------------------------- TRC fill
def _first_index(xyz: np.ndarray, names: list[str], window: list[Any]) -> int | None:
    """The frame index of the TRC's row 0: the frame set whose reconstruction is
    that row (and the next 49), found by content (rows carry no absolute index)."""
    by_index = {s.index: s for s in window}

    def row_of(snap: Any) -> np.ndarray:
        rec = snap.reconstruction
        where = {n: i for i, n in enumerate(rec.names)}
        out = np.full((len(names), 3), np.nan)
        for m, n in enumerate(names):
            if n in where and rec.valid[where[n]]:
                out[m] = rec.xyz[where[n]]
        return out

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        fa, fb = np.isfinite(a), np.isfinite(b)
        return bool(np.array_equal(fa, fb) and np.allclose(a[fa], b[fb], atol=1e-4))

    # Row 0 is (about) the first frame set collected (collection starts just before).
    for k in sorted(by_index)[:500]:
        rows = [r for r in range(min(50, len(xyz))) if (k + r) in by_index]
        if rows and all(same(xyz[r], row_of(by_index[k + r])) for r in rows):
            return k
    return None


def trc_fill(trc_path: Path, window: list[Any]) -> dict[str, Any]:
    from openmocap_studio.io.trc import read_trc

    traj = read_trc(trc_path)
    filled = np.all(np.isfinite(traj.xyz), axis=2)
    return {
        "trc_rows": int(filled.shape[0]),
        "trc_markers": int(filled.shape[1]),
        "trc_fill": float(filled.mean()) if filled.size else 0.0,
        "trc_first_index": _first_index(traj.xyz, list(traj.names), window),
        "_trc_names": list(traj.names),
        "_trc_filled": filled,
    }


def offline_fill(
    core: Any, args: argparse.Namespace, names: list[str], first: int, rows: int
) -> dict[str, Any]:
    """The offline pipeline on the same frames (0..first+rows-1 of the same synthetic
    rig, labelled at frame 0 like the live one): share of the same TRC cells filled."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import scene_from_name_or_file
    from openmocap_studio.cameras.synth_take import initial_labels
    from openmocap_studio.pipeline.runner import MocapPipeline

    start = time.perf_counter()
    scene = scene_from_name_or_file(args.scene, rate_hz=args.fps, seed=0)
    rig = SyntheticRig.around(scene, args.cameras, width=640, height=480, seed=0)
    cameras = rig.cameras(noise_sigma=2.0, seed=0, realtime=False, fps=args.fps, loop=True)
    labels = initial_labels(cameras, 0)
    pipeline = MocapPipeline(rig.calibration, labels.names, core.settings().pipeline_settings())
    pipeline.schedule_labels(labels)
    last = first + rows
    filled = np.zeros((rows, len(names)), bool)

    def render(i: int) -> dict[str, np.ndarray]:
        return {c.camera_id: c.render(i) for c in cameras}

    with ThreadPoolExecutor(max_workers=2) as pool:  # rendering releases the GIL
        ahead = 16
        pending = [pool.submit(render, i) for i in range(min(ahead, last))]
        for i in range(last):
            images = pending[i].result()
            pending[i] = None  # type: ignore[call-overload]
            if i + ahead < last:
                pending.append(pool.submit(render, i + ahead))
            rec = pipeline.process(images, i, i / args.fps).reconstruction
            if i >= first:
                where = {n: k for k, n in enumerate(rec.names)}
                ok = np.all(np.isfinite(rec.xyz), axis=1) & rec.valid
                for m, n in enumerate(names):
                    k = where.get(n)
                    filled[i - first, m] = k is not None and bool(ok[k])
    return {"offline_fill": float(filled.mean()), "offline_s": time.perf_counter() - start}


# ----------------------------------------------------------------------- idle
def run_idle(args: argparse.Namespace) -> dict[str, Any]:
    """The studio as a user leaves it: a take played to its end, nothing playing."""
    from PySide6.QtCore import QSettings, QTimer
    from PySide6.QtWidgets import QApplication

    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import WalkingScene
    from openmocap_studio.cameras.synth_take import render_take
    from openmocap_studio.gui.common import prepare_qt
    from openmocap_studio.gui.main_window import MainWindow
    from openmocap_studio.runtime.remote_core import RemoteCore, yield_cpu_to_engine

    global ENGINE_PID
    out_dir = Path(tempfile.mkdtemp(prefix="bench_idle_"))
    try:
        scene = WalkingScene()
        take = out_dir / "take"
        render_take(scene, SyntheticRig.around(scene, args.cameras, seed=0), take, frames=100)
        prepare_qt()
        app = QApplication.instance() or QApplication(sys.argv[:1])
        core = RemoteCore()
        yield_cpu_to_engine()
        ENGINE_PID = core.engine_pid
        core.open_take(take)
        core.start()
        settings = QSettings(str(out_dir / "studio.ini"), QSettings.Format.IniFormat)
        window = MainWindow(core=core, settings=settings, gl_view=args.gl)
        window.error_dialogs = False
        window.show()
        core.play()
        result: dict[str, Any] = {}
        state = {"phase": "playing", "t0": 0.0, "cpu0": 0.0, "drawn": 0}

        def tick() -> None:
            now = time.perf_counter()
            if state["phase"] == "playing" and not core.is_playing:
                state.update(phase="settle", t0=now)
            elif state["phase"] == "settle" and now - state["t0"] > SETTLE_S:
                state.update(phase="measure", t0=now, cpu0=_cpu_s(), drawn=window.frames_drawn)
            elif state["phase"] == "measure" and now - state["t0"] >= args.seconds:
                elapsed = now - state["t0"]
                result.update(
                    idle_cpu_cores=(_cpu_s() - state["cpu0"]) / elapsed,
                    idle_frames_drawn=window.frames_drawn - state["drawn"],
                    idle_s=elapsed,
                    position=core.position,
                    frame_count=core.frame_count,
                )
                app.exit(0)

        timer = QTimer()
        timer.timeout.connect(tick)
        timer.start(100)
        app.exec()
        timer.stop()
        window.close()
        core.close()
    finally:
        shutil.rmtree(out_dir, ignore_errors=True)
    return result


# ----------------------------------------------------------------------- modes
def _burner() -> subprocess.Popen:
    """A second process burning one core until terminated."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 0
    while time.perf_counter() < end:
        x += 1


def run_mode(args: argparse.Namespace) -> dict[str, Any]:
    from openmocap_studio.runtime.core import MocapCore

    mode = args.mode
    out_dir = Path(tempfile.mkdtemp(prefix="bench_studio_"))
    trc_path = out_dir / "live.trc"
    load = os.getloadavg()[0]
    burner = _burner() if args.burn else None
    collector = None
    try:
        if mode in WINDOW_MODES:
            from PySide6.QtCore import QSettings, QTimer
            from PySide6.QtWidgets import QApplication

            from openmocap_studio.gui.common import prepare_qt

            prepare_qt()
            app = QApplication.instance() or QApplication(sys.argv[:1])
        remote = mode in WINDOW_MODES and args.engine == "process"
        if remote:
            from openmocap_studio.runtime.remote_core import RemoteCore, yield_cpu_to_engine

            global ENGINE_PID
            core = RemoteCore()
            yield_cpu_to_engine()  # as the studio's main()
            ENGINE_PID = core.engine_pid
        else:
            core = MocapCore.instance()
        core.use_synthetic_rig(args.cameras, args.scene, args.fps, realtime=True)
        sets = FrameSets(core)
        core.start()
        m = Measurement(core, sets, trc_path)
        if mode in WINDOW_MODES:
            from openmocap_studio.gui.main_window import MainWindow

            settings = QSettings(str(out_dir / "studio.ini"), QSettings.Format.IniFormat)
            window = MainWindow(
                core=core, settings=settings, gl_view=args.gl, display_hz=args.display_hz
            )
            window.error_dialogs = False
            window.show()
            # As the studio's main(): garbage is collected on the GUI thread only, and
            # what exists once the window is up is kept out of every collection.
            gc.disable()
            gc.collect()
            gc.freeze()
            collector = QTimer()
            collector.timeout.connect(gc.collect)
            collector.start(2000)
            result = measure_window(app, window, args.seconds, m, slow=mode == "slow-gui")
            window.close()  # stops the core (joins its threads)
        else:
            result = measure_headless(core, args.seconds, m)
        core.stop()
        if burner is not None:
            burner.terminate()
            burner.wait()
            burner = None
        result.pop("_window")
        all_sets = result.pop("_all_sets")
        if trc_path.is_file() and not result.get("recording_error"):
            fill = trc_fill(trc_path, all_sets)
            names = fill.pop("_trc_names")
            fill.pop("_trc_filled")
            result.update(fill)
            first = fill["trc_first_index"]
            if args.offline and first is not None and fill["trc_rows"]:
                off = offline_fill(core, args, names, first, fill["trc_rows"])
                result.update(off)
                result["trc_vs_offline"] = (
                    result["trc_fill"] / off["offline_fill"] if off["offline_fill"] else 0.0
                )
        if remote:
            core.close()
        MocapCore.reset_instance()
    finally:
        if collector is not None:
            collector.stop()
            gc.enable()
        if burner is not None:
            burner.terminate()
            burner.wait()
        shutil.rmtree(out_dir, ignore_errors=True)
    result.update(
        mode=mode, burn=bool(args.burn), fps=args.fps, load_before=load, engine=args.engine
    )
    return result


# ---------------------------------------------------------------------- report
def _fmt(key: str, r: dict[str, Any]) -> str:
    v = r.get(key)
    if v is None:
        return "n/a"
    if key == "dropped":
        return f"{v} ({100 * r['dropped_share']:.1f} %)"
    if key in ("trc_fill", "offline_fill", "trc_vs_offline"):
        return f"{100 * v:.1f} %"
    if key in ("frame_sets", "trc_rows"):
        return f"{v:.0f}"
    if key == "produced_per_camera":
        return f"{v:.0f} / {r['expected_per_camera']:.0f}"
    if key.endswith("_ms"):
        return f"{v:.2f} ms" if key.startswith("latency") else f"{v:.3f} ms"
    if key == "cpu_cores":
        return f"{v:.2f}"
    return f"{v:.1f}"


ROWS = (
    ("produced_per_camera", "camera frames produced / expected (per camera)"),
    ("frame_sets", "frame sets processed"),
    ("dropped", "camera frames dropped (share)"),
    ("camera_fps", "camera fps (produced / s)"),
    ("latency_median_ms", "frame -> 3D latency median"),
    ("latency_p95_ms", "frame -> 3D latency p95"),
    ("latency_max_ms", "frame -> 3D latency max"),
    ("display_fps", "display fps (frames drawn / s)"),
    ("cpu_cores", "process CPU (cores)"),
    ("trc_rows", "TRC rows recorded"),
    ("trc_fill", "TRC marker cells filled"),
    ("offline_fill", "offline fill, same frames"),
    ("trc_vs_offline", "TRC fill / offline fill"),
    ("stage_detect_ms", "stage detect (median)"),
    ("stage_track_ms", "stage track (median)"),
    ("stage_reconstruct_ms", "stage reconstruct (median)"),
    ("stage_write_ms", "stage write (median)"),
)


def print_table(results: list[dict[str, Any]], args: argparse.Namespace) -> None:
    r0 = results[0]
    print(
        f"\n{r0['cameras']} cameras x {args.fps:g} Hz, {args.seconds:g} s per mode"
        + (", one core burnt by another process" if args.burn else "")
        + ("" if args.gl else ", window without the 3D view")
        + f"; {os.cpu_count()} cores, load average before: "
        + ", ".join(f"{r['mode']} {r['load_before']:.1f}" for r in results)
    )
    head = ["", *[r["mode"] for r in results], "target"]
    rows = [head]
    for key, text in ROWS:
        if not any(key in r for r in results):
            continue
        cells = []
        for r in results:
            cell = _fmt(key, r) if key in r else "-"
            if key in TARGETS and key in r and not TARGETS[key][1](r[key]):
                cell += " !"
            cells.append(cell)
        rows.append([text, *cells, TARGETS.get(key, ("",))[0]])
    widths = [max(len(row[k]) for row in rows) for k in range(len(head))]
    for row in rows:
        print("  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in
                        enumerate(zip(row, widths, strict=True))))  # fmt: skip
    print("(! = misses its target)")
    for r in results:
        if r.get("recording_error"):
            print(f"{r['mode']}: no TRC: {r['recording_error']}")
        if "offline_s" in r:
            print(f"{r['mode']}: offline reference took {r['offline_s']:.1f} s; "
                  f"frame sets from the {r['collected_by']}")  # fmt: skip


# ------------------------------------------------------------------------ main
def _child_command(mode: str, args: argparse.Namespace, out: Path) -> list[str]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--mode", mode]
    cmd += ["--seconds", str(args.seconds), "--cameras", str(args.cameras)]
    cmd += ["--fps", str(args.fps), "--scene", args.scene, "--json", str(out)]
    if args.burn:
        cmd.append("--burn")
    if not args.offline:
        cmd.append("--no-offline")
    if not args.gl:
        cmd.append("--no-gl")
    cmd += ["--engine", args.engine]
    if args.display_hz is not None:
        cmd += ["--display-hz", str(args.display_hz)]
    return cmd


def _with_display(cmd: list[str]) -> list[str]:
    """``cmd`` under Xvfb (24-bit) when there is no display."""
    if os.environ.get("DISPLAY"):
        return cmd
    if shutil.which("xvfb-run") is None:
        raise SystemExit("bench: window modes need a DISPLAY or xvfb-run")
    return ["xvfb-run", "-a", "-s", XVFB_SCREEN, *cmd]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mode", choices=[*MODES, "all", "idle"], default="headless")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--cameras", type=int, default=4)
    p.add_argument("--fps", type=float, default=100.0)
    p.add_argument("--scene", default="walking")
    p.add_argument("--burn", action="store_true", help="burn one core in another process")
    p.add_argument(
        "--no-offline", dest="offline", action="store_false", help="skip the offline reference"
    )
    p.add_argument("--no-gl", dest="gl", action="store_false", help="window modes: no 3D view")
    p.add_argument("--json", type=Path, help="also write the results here (JSON)")
    p.add_argument(
        "--display-hz",
        type=float,
        help="window modes: the display rate (default: the studio's, 30 Hz)",
    )
    p.add_argument(
        "--engine",
        choices=("process", "thread"),
        default="process",
        help="window modes: the capture engine in its own process (the studio's default)",
    )
    args = p.parse_args()

    if args.mode == "all":
        results = []
        with tempfile.TemporaryDirectory() as tmp:
            for mode in MODES:
                out = Path(tmp) / f"{mode}.json"
                cmd = _child_command(mode, args, out)
                if mode in WINDOW_MODES:
                    cmd = _with_display(cmd)
                print(f"--- {mode}: {' '.join(cmd)}", flush=True)
                code = subprocess.call(cmd)
                if code != 0 or not out.is_file():
                    print(f"--- {mode} failed (exit {code})")
                    continue
                results.append(json.loads(out.read_text()))
        if not results:
            return 1
        print_table(results, args)
        if args.json:
            args.json.write_text(json.dumps(results, indent=1))
        return 0

    if args.mode == "idle":
        if not os.environ.get("DISPLAY"):
            cmd = _with_display([sys.executable, str(Path(__file__).resolve()), *sys.argv[1:]])
            return subprocess.call(cmd)
        os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
        r = run_idle(args)
        print(
            f"idle studio (take of {r['frame_count']} frames played to frame {r['position']}, "
            f"nothing playing), {r['idle_s']:.0f} s: window + engine processes "
            f"{100 * r['idle_cpu_cores']:.1f} % of one core (target <= 5 %), "
            f"{r['idle_frames_drawn']} frames drawn"
        )
        if args.json:
            args.json.write_text(json.dumps(r, indent=1))
        sys.stdout.flush()
        os._exit(0)
    if args.mode in WINDOW_MODES and not os.environ.get("DISPLAY"):
        cmd = _with_display([sys.executable, str(Path(__file__).resolve()), *sys.argv[1:]])
        return subprocess.call(cmd)
    if args.mode in WINDOW_MODES:
        os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    result = run_mode(args)
    print_table([result], args)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    # Threads the core may leave behind must not keep the interpreter.
    sys.stdout.flush()
    if threading.active_count() > 1:
        os._exit(0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
