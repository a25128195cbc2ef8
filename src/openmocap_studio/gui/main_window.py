"""The studio's main window: an MDI area with a pane per camera, the 3D view and
diagnostics; menus, toolbar, status bar and the parameters dock.

One QTimer ticks at the top display rate (60 Hz) and draws at the display rate
(``display_hz``: 30 by default, at most 60; the Windows menu's "Display rate"
keeps a choice in QSettings) on average, making up after a stall the frames the
busy GUI thread could not draw (gui/display_budget.py). Each drawing tick the
camera panes and the 3D view compare the core's latest snapshots with the ones
they show and repaint only a new one; the diagnostics and the status bar look
every few ticks and also change only what changed. A tick that comes late (the
GUI thread was busy) draws the latest snapshot once: frames in between are
skipped, never queued. So an idle studio (paused, a take at its end) paints
nothing, which matters twice here: every millisecond of Python on the GUI thread
competes for the GIL with the capture threads, and with a GL view in the window
every repaint of any widget is composed through (software) OpenGL.
Worker threads never touch a widget.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import QByteArray, QRect, QSettings, Qt, QTimer
from PySide6.QtGui import QAction, QActionGroup, QCloseEvent, QKeySequence, QShowEvent
from PySide6.QtWidgets import (
    QCheckBox,
    QDialog,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMdiArea,
    QMdiSubWindow,
    QMessageBox,
    QSlider,
    QSpinBox,
    QToolBar,
    QWidget,
)

from openmocap_studio import __version__ as _version
from openmocap_studio.errors import InputError
from openmocap_studio.gui.camera_view import CameraView
from openmocap_studio.gui.common import STAGES, default_core, icon, safe_disconnect, state_name
from openmocap_studio.gui.diagnostics import DiagnosticsView
from openmocap_studio.gui.dialogs import SyntheticRigDialog
from openmocap_studio.gui.display_budget import DisplayBudget
from openmocap_studio.gui.parameters_panel import ParametersPanel

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

SETTINGS_ORG = "OpenMoCap Studio"
SETTINGS_APP = "studio"
#: Display rate of the window (Hz): default, the most it takes, the menu's choices.
DEFAULT_DISPLAY_HZ = 30.0
MAX_DISPLAY_HZ = 60.0
DISPLAY_RATES = (15.0, 30.0, 60.0)
DEFAULT_POLL_HZ = DEFAULT_DISPLAY_HZ  # the former name
#: The 3D view draws at most this often (on llvmpipe a 3D frame costs as much as
#: all camera panes); at the default display rate that is every drawn frame, but
#: it makes up none after a stall (the panes do).
GL_MAX_HZ = 30.0
#: While the capture is overloaded, the panes and the 3D view are drawn this often, Hz.
OVERLOADED_DISPLAY_HZ = 5.0
#: After a stall of the GUI thread, at most this many seconds' worth of frames
#: are made up (one per tick at the top rate).
CATCH_UP_S = 0.2
#: Seconds between looks of the slower parts: the diagnostics plot is for reading,
#: not watching.
DIAGNOSTICS_PERIOD_S = 1.0
STATUS_PERIOD_S = 0.25
#: Window over which :attr:`MainWindow.display_fps` counts the frames drawn (s).
DISPLAY_FPS_WINDOW_S = 1.0


def next_free_path(path: Path) -> Path:
    """``path``, or ``name_2.ext``, ``name_3.ext``... the first that does not exist
    (a later recording never overwrites or appends to an earlier one)."""
    if not path.exists():
        return path
    k = 2
    while True:
        candidate = path.with_name(f"{path.stem}_{k}{path.suffix}")
        if not candidate.exists():
            return candidate
        k += 1


def _float_or(value: object, default: float) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return default


def _set_text(label: QLabel, text: str) -> None:
    if label.text() != text:
        label.setText(text)


def _set_style(widget: QWidget, sheet: str) -> None:
    if widget.styleSheet() != sheet:
        widget.setStyleSheet(sheet)


def _format_duration(seconds: float) -> str:
    minutes, secs = divmod(max(0.0, seconds), 60.0)
    return f"{int(minutes):02d}:{secs:06.3f}"


class MainWindow(QMainWindow):
    """The studio on ``core`` (default ``MocapCore.instance()``).

    Args:
        settings: where window geometry and the display rate are kept (default the
            user's QSettings).
        display_hz: how often the panes look at the core's latest results (Hz,
            clamped to 1..60); None: the rate kept in ``settings``, else 30.
        poll_hz: the former name of ``display_hz``.
        gl_view: False: no 3D view (software GL is the costliest pane under Xvfb;
            with a GL widget in the window every repaint is composed through GL).
    """

    def __init__(
        self,
        parent: QWidget | None = None,
        core: StudioCore | None = None,
        *,
        settings: QSettings | None = None,
        display_hz: float | None = None,
        poll_hz: float | None = None,
        gl_view: bool = True,
    ) -> None:
        super().__init__(parent)
        self._core = core if core is not None else default_core()
        self._settings = settings if settings is not None else QSettings(SETTINGS_ORG, SETTINGS_APP)
        self.setWindowTitle("OpenMoCap Studio")
        self.setWindowIcon(icon("studio"))
        self.setObjectName("mainWindow")
        self.mdi = QMdiArea()
        self.mdi.setViewMode(QMdiArea.ViewMode.SubWindowView)
        self.setCentralWidget(self.mdi)
        self.camera_views: dict[str, CameraView] = {}
        self.camera_windows: dict[str, QMdiSubWindow] = {}
        self.gl_view: Any = None
        self.gl_window: QMdiSubWindow | None = None
        self.diagnostics = DiagnosticsView(core=self._core)
        self.diagnostics_window = self._add_window(self.diagnostics, "Diagnostics", "diagnostics")
        self.parameters = ParametersPanel(self, core=self._core)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, self.parameters)
        #: file the next recording goes to (None: ask); see :meth:`start_recording`
        self.recording_file: Path | None = None
        #: display ticks run, and those that drew something new (see :attr:`display_fps`)
        self.ticks = 0
        self.frames_drawn = 0
        self._drawn_times: deque[float] = deque()
        self._last_refresh = {"diagnostics": -1e9, "status": -1e9, "panes": -1e9}
        self._display_hz = DEFAULT_DISPLAY_HZ
        self._shown_position: tuple[int | None, int] | None = None
        self._arranged = False
        self._updating_position = False
        self._build_actions()
        self._build_menus()
        self._build_toolbar()
        self._build_status_bar()
        if gl_view:
            self._create_gl_view()
        self._timer = QTimer(self)
        self._timer.setObjectName("pollTimer")
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self._tick)
        self._timer.setInterval(math.floor(1000.0 / MAX_DISPLAY_HZ))
        if display_hz is None:
            display_hz = poll_hz
        if display_hz is None:
            display_hz = _float_or(self._settings.value("display/hz"), DEFAULT_DISPLAY_HZ)
        self.set_display_rate(display_hz, remember=False)
        self._connect_core()
        self._on_source_changed()
        self._on_state_changed(state_name(self._core.state))
        self._restore_geometry()
        self._timer.start()

    # ------------------------------------------------------------ core wiring
    @property
    def core(self) -> Any:
        return self._core

    def _core_signals(self) -> list[tuple[Any, Callable[..., None]]]:
        c = self._core
        return [
            (c.sourceChanged, self._on_source_changed),
            (c.stateChanged, self._on_state_changed),
            (c.stageChanged, self._on_stage_changed),
            (c.namesChanged, self._on_names_changed),
            (c.playbackChanged, self._on_playback_changed),
            (c.recordingFinished, self._on_recording_finished),
            (c.takeRecordingFinished, self._on_take_recording_finished),
            (c.error, self.show_error),
        ]

    def _connect_core(self) -> None:
        for signal, slot in self._core_signals():
            signal.connect(slot)

    def _disconnect_core(self) -> None:
        for signal, slot in self._core_signals():
            safe_disconnect(signal, slot)

    # ---------------------------------------------------------------- windows
    def _add_window(self, widget: QWidget, title: str, icon_name: str) -> QMdiSubWindow:
        sub = self.mdi.addSubWindow(widget)
        sub.setWindowTitle(title)
        sub.setWindowIcon(icon(icon_name))
        sub.setObjectName(f"window:{title}")
        # Closing a pane hides it (Windows menu brings it back); the widget lives on.
        sub.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose, False)
        sub.show()
        return sub

    def _create_gl_view(self) -> None:
        try:
            from openmocap_studio.gui.gl_view import VisualizationView
        except ImportError as exc:  # PyOpenGL missing: the studio still runs
            self.statusBar().showMessage(f"3D view unavailable: {exc}")
            return
        self.gl_view = VisualizationView(core=self._core)
        self.gl_view.message.connect(self._status_message)
        # Its context menu (the view's actions): Reset view, then the labelling.
        separator = QAction(self.gl_view)
        separator.setSeparator(True)
        self.gl_view.addActions([separator, self.create_rigid_body_action])
        self.gl_window = self._add_window(self.gl_view, "3D visualization", "view3d")
        self._rebuild_windows_menu()

    def _rebuild_camera_windows(self) -> None:
        ids = list(self._core.camera_ids)
        if ids == list(self.camera_views):
            return
        for sub in list(self.camera_windows.values()):
            self.mdi.removeSubWindow(sub)
            sub.deleteLater()
        self.camera_views.clear()
        self.camera_windows.clear()
        for cid in ids:
            view = CameraView(cid, core=self._core)
            view.message.connect(self._status_message)
            w, h = self._core.camera_resolution(cid)
            self.camera_views[cid] = view
            self.camera_windows[cid] = self._add_window(view, f"Camera {cid} ({w}x{h})", "camera")
        self._arranged = False
        if self.isVisible():
            self.arrange_default()
        self._rebuild_windows_menu()

    def arrange_default(self) -> None:
        """Cameras in a grid on the left, the 3D view top right, diagnostics below it."""
        area = self.mdi.viewport().rect()
        if area.width() < 100 or area.height() < 100:
            return
        n = len(self.camera_windows)
        left_w = int(area.width() * 0.55) if n else 0
        if n:
            cols = math.ceil(math.sqrt(n))
            rows = math.ceil(n / cols)
            cw, ch = left_w // cols, area.height() // rows
            for k, sub in enumerate(self.camera_windows.values()):
                sub.showNormal()
                sub.setGeometry((k % cols) * cw, (k // cols) * ch, cw, ch)
        right_w = area.width() - left_w
        top_h = int(area.height() * 0.6)
        if self.gl_window is not None:
            self.gl_window.showNormal()
            self.gl_window.setGeometry(left_w, 0, right_w, top_h)
        self.diagnostics_window.showNormal()
        self.diagnostics_window.setGeometry(left_w, top_h, right_w, area.height() - top_h)
        self._arranged = True

    def showEvent(self, event: QShowEvent) -> None:
        super().showEvent(event)
        if not self._arranged:
            QTimer.singleShot(0, self.restore_layout)

    def _all_windows(self) -> list[QMdiSubWindow]:
        subs = [*self.camera_windows.values()]
        if self.gl_window is not None:
            subs.append(self.gl_window)
        return [*subs, self.diagnostics_window]

    def restore_layout(self) -> None:
        """The sub-windows where they were last time (same windows), else the default."""
        saved = {}
        for sub in self._all_windows():
            rect = self._settings.value(f"windows/{sub.objectName()}")
            if not isinstance(rect, QRect) or rect.isEmpty():
                self.arrange_default()
                return
            saved[sub] = rect
        for sub, rect in saved.items():
            sub.showNormal()
            sub.setGeometry(rect)
        self._arranged = True

    def _show_window(self, sub: QMdiSubWindow) -> None:
        sub.show()
        sub.widget().show()
        self.mdi.setActiveSubWindow(sub)

    # ---------------------------------------------------------------- actions
    def _action(
        self,
        text: str,
        slot: Callable[..., Any],
        shortcut: QKeySequence | str | None = None,
        icon_name: str | None = None,
        tip: str | None = None,
    ) -> QAction:
        action = QAction(text, self)
        if icon_name:
            action.setIcon(icon(icon_name))
        if shortcut is not None:
            action.setShortcut(QKeySequence(shortcut))
            action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        if tip:
            action.setStatusTip(tip)
            action.setToolTip(tip)
        action.triggered.connect(lambda _=False: slot())
        self.addAction(action)  # shortcuts work even with the menu bar hidden
        return action

    def _build_actions(self) -> None:
        a = self._action
        self.open_take_action = a(
            "&Open take…",
            self._open_take_dialog,
            QKeySequence.StandardKey.Open,
            tip="Replay a take folder through the pipeline",
        )
        self.synthetic_action = a(
            "&Synthetic rig…",
            self._synthetic_dialog,
            "Ctrl+Shift+N",
            tip="Cameras filming a synthetic scene",
        )
        self.cameras_action = a(
            "&Cameras…",
            self.open_cameras_dialog,
            tip="Find the webcams and PS3 Eyes plugged in, open several, see their settings",
        )
        self.load_skeleton_action = a(
            "Load s&keleton…",
            self._load_skeleton_dialog,
            tip="BVH file: its joints become the marker names",
        )
        self.load_names_action = a(
            "Load &names…", self._load_names_dialog, tip="Text file, one marker name a line"
        )
        self.load_labels_action = a("&Load labels…", self._load_labels_dialog)
        self.save_labels_action = a("Sa&ve labels…", self._save_labels_dialog)
        self.load_marker_set_action = a(
            "Load &marker set…",
            self._load_marker_set_dialog,
            tip="Label with no clicks from a marker set (markers, segments, rigid bodies)",
        )
        self.save_marker_set_action = a(
            "Save marker se&t…",
            self._save_marker_set_dialog,
            tip="The marker set in use, or one learned from the last seconds' frame sets",
        )
        self.create_rigid_body_action = a(
            "Create &rigid body…",
            self.open_rigid_body_dialog,
            tip="Make a rigid body of named markers at their latest positions",
        )
        self.quit_action = a("&Quit", self.close, QKeySequence.StandardKey.Quit)
        self.stream_action = a(
            "Stream &OSC…",
            self.toggle_stream,
            tip="Send every reconstructed frame over OSC (docs/streaming.md)",
        )
        self.stream_action.setCheckable(True)
        self.record_action = a(
            "Start &recording", self.start_recording, "Ctrl+R", "record", "Start recording (Ctrl+R)"
        )
        self.stop_record_action = a(
            "S&top recording",
            self.stop_recording,
            "Ctrl+Shift+R",
            "stop",
            "Stop recording (Ctrl+Shift+R)",
        )
        self.record_file_action = a(
            "Recording &file…", self._choose_recording_file, tip="Where the next recording goes"
        )
        self.csv_action = QAction("Also write &CSV", self, checkable=True)
        self.record_take_action = a(
            "Record &take…",
            self.toggle_take_recording,
            tip="Record the raw camera frames (and their POIs) into a take folder",
        )
        self.calibrate_action = a(
            "&Calibrate cameras…",
            self.open_calibration,
            tip="Wand, chessboard or self-calibration of the rig",
        )
        self.play_action = a("&Play", self.toggle_play, "Space", "play", "Play / pause (Space)")
        self.step_action = a(
            "S&tep", lambda: self.step(1), "Right", "step", "One frame forward (Right)"
        )
        self.loop_action = QAction("&Loop take", self, checkable=True)
        self.loop_action.toggled.connect(self._core.set_loop)
        self.tile_action = a("&Tile", self.mdi.tileSubWindows, icon_name="tile")
        self.cascade_action = a("&Cascade", self.mdi.cascadeSubWindows, icon_name="cascade")
        self.layout_action = a("&Studio layout", self.arrange_default)
        self.about_action = a("&About OpenMoCap Studio", self.about)

    def _build_menus(self) -> None:
        bar = self.menuBar()
        file = bar.addMenu("&File")
        file.addActions([self.open_take_action, self.synthetic_action, self.cameras_action])
        file.addSeparator()
        file.addActions([self.load_skeleton_action, self.load_names_action])
        file.addSeparator()
        file.addActions([self.load_labels_action, self.save_labels_action])
        file.addActions([self.load_marker_set_action, self.save_marker_set_action])
        file.addSeparator()
        from openmocap_studio.gui.edit_menu import EditMenu
        from openmocap_studio.gui.export_dialog import open_export_dialog

        self.export_action = file.addAction(
            "&Export take…", lambda: open_export_dialog(self, self._core)
        )
        file.addSeparator()
        file.addAction(self.quit_action)
        self.edit_menu = EditMenu(self)
        bar.addMenu(self.edit_menu)
        self.labelling_menu = bar.addMenu("&Labelling")
        self.labelling_menu.addAction(self.create_rigid_body_action)
        self.labelling_menu.addSeparator()
        self.labelling_menu.addActions([self.load_marker_set_action, self.save_marker_set_action])
        capture = bar.addMenu("&Capture")
        capture.addActions([self.record_action, self.stop_record_action])
        capture.addSeparator()
        capture.addActions([self.record_file_action, self.csv_action])
        capture.addSeparator()
        capture.addAction(self.record_take_action)
        capture.addSeparator()
        capture.addAction(self.calibrate_action)
        capture.addAction(self.stream_action)
        capture.addSeparator()
        capture.addActions([self.play_action, self.step_action, self.loop_action])
        self.algorithms_menu = bar.addMenu("&Algorithms")
        self.stage_actions: dict[str, dict[str, QAction]] = {}
        for stage, title in STAGES:
            sub = self.algorithms_menu.addMenu(title)
            group = QActionGroup(sub)
            group.setExclusive(True)
            self.stage_actions[stage] = {}
            current = self._core.current_stage(stage)
            for name in self._core.available(stage):
                action = sub.addAction(name)
                action.setCheckable(True)
                action.setChecked(name == current)
                group.addAction(action)
                action.triggered.connect(lambda _=False, s=stage, n=name: self.set_stage(s, n))
                self.stage_actions[stage][name] = action
        self.windows_menu = bar.addMenu("&Windows")
        help_menu = bar.addMenu("&Help")
        help_menu.addAction(self.about_action)
        self._rebuild_windows_menu()

    def _rebuild_windows_menu(self) -> None:
        menu = getattr(self, "windows_menu", None)
        if menu is None:
            return
        menu.clear()
        menu.addActions([self.tile_action, self.cascade_action, self.layout_action])
        menu.addSeparator()
        windows = [*self.camera_windows.values()]
        if self.gl_window is not None:
            windows.append(self.gl_window)
        windows.append(self.diagnostics_window)
        self.window_actions: dict[str, QAction] = {}
        for sub in windows:
            action = menu.addAction(sub.windowIcon(), sub.windowTitle())
            action.triggered.connect(lambda _=False, s=sub: self._show_window(s))
            self.window_actions[sub.windowTitle()] = action
        menu.addSeparator()
        menu.addAction(self.parameters.toggleViewAction())
        menu.addSeparator()
        rates = menu.addMenu("&Display rate")
        group = QActionGroup(rates)
        group.setExclusive(True)
        self.display_rate_actions: dict[float, QAction] = {}
        for hz in DISPLAY_RATES:
            action = rates.addAction(f"{hz:g} fps")
            action.setCheckable(True)
            action.setChecked(hz == getattr(self, "_display_hz", None))
            group.addAction(action)
            action.triggered.connect(lambda _=False, r=hz: self.set_display_rate(r))
            self.display_rate_actions[hz] = action

    def _build_toolbar(self) -> None:
        bar = QToolBar("Capture")
        bar.setObjectName("captureToolbar")
        self.addToolBar(bar)
        bar.addActions([self.record_action, self.stop_record_action])
        self.capture_time_label = QLabel(" 00:00.000 ")
        self.capture_time_label.setToolTip("Measured capture time of the recording")
        self.capture_time_label.setStyleSheet("font-family: monospace; padding: 0 6px;")
        bar.addWidget(self.capture_time_label)
        bar.addSeparator()
        bar.addActions([self.play_action, self.step_action])
        bar.addAction(self.stream_action)
        self.loop_box = QCheckBox("Loop")
        self.loop_box.toggled.connect(self.loop_action.setChecked)
        self.loop_action.toggled.connect(self.loop_box.setChecked)
        bar.addWidget(self.loop_box)
        self.frame_slider = QSlider(Qt.Orientation.Horizontal)
        self.frame_slider.setMinimumWidth(240)
        self.frame_slider.setToolTip("Frame of the take (drag to seek)")
        self.frame_slider.valueChanged.connect(self._slider_moved)
        bar.addWidget(self.frame_slider)
        self.frame_spin = QSpinBox()
        self.frame_spin.setKeyboardTracking(False)
        self.frame_spin.setToolTip("Frame index")
        self.frame_spin.valueChanged.connect(self._slider_moved)
        bar.addWidget(self.frame_spin)
        self.frame_total = QLabel()
        bar.addWidget(self.frame_total)

    def _build_status_bar(self) -> None:
        status = self.statusBar()
        self.cameras_label = QLabel()
        self.dropped_label = QLabel()
        self.display_label = QLabel()
        self.display_label.setToolTip("Frames the window drew in the last second")
        self.recording_label = QLabel()
        for label in (
            self.cameras_label,
            self.dropped_label,
            self.display_label,
            self.recording_label,
        ):
            status.addPermanentWidget(label)

    # ------------------------------------------------------------------ poll
    @property
    def display_hz(self) -> float:
        """Display ticks per second asked for (the most frames drawn per second)."""
        return self._display_hz

    def set_display_rate(self, hz: float, *, remember: bool = True) -> None:
        """Look at the core ``hz`` times a second (clamped to 1..60); ``remember``
        keeps it in the settings for the next start."""
        hz = min(max(float(hz), 1.0), MAX_DISPLAY_HZ)
        self._display_hz = hz
        self._budget = DisplayBudget(hz, hz * CATCH_UP_S)
        self._gl_budget = DisplayBudget(min(GL_MAX_HZ, hz), 1.0)
        for rate, action in getattr(self, "display_rate_actions", {}).items():
            action.setChecked(rate == hz)
        if remember:
            self._settings.setValue("display/hz", hz)

    def set_poll_rate(self, hz: float) -> None:
        """Display rate of the panes (Hz); the former name of :meth:`set_display_rate`."""
        self.set_display_rate(hz, remember=False)

    def _tick(self) -> None:
        """The timer: a frame is drawn when the display's budget allows one."""
        if self._budget.due(time.perf_counter()) and self.poll():
            self._budget.spend()

    def poll(self) -> bool:
        """One display frame: each pane compares the core's latest snapshot with the
        one it shows and repaints only a new one. True when anything new was drawn.

        Nothing here waits or queues: a late tick (the GUI thread was busy) draws
        only the latest snapshot, and a tick with nothing new paints nothing."""
        self.ticks += 1
        now = time.perf_counter()
        drew = False
        # The capture first: while it does not keep up (frames are being lost), the
        # panes are drawn at OVERLOADED_DISPLAY_HZ only, and the time goes to it.
        yielding = bool(getattr(self._core, "overloaded", False)) and (
            now - self._last_refresh["panes"] < 1.0 / OVERLOADED_DISPLAY_HZ
        )
        if not yielding:
            self._last_refresh["panes"] = now
            for view in self.camera_views.values():
                if view.isVisible() and view.refresh():
                    drew = True
        gl = self.gl_view
        # The 3D view has a budget of its own that makes up no frame: after a stall
        # of the GUI thread the camera panes catch up, one new frame a tick, and
        # the 3D view (on llvmpipe a frame of it costs as much as all the panes)
        # draws every other one of those ticks.
        gl_due = self._gl_budget.due(now)
        if not yielding and gl is not None and gl_due and gl.isVisible() and gl.refresh():
            self._gl_budget.spend()
            drew = True
        if now - self._last_refresh["diagnostics"] >= DIAGNOSTICS_PERIOD_S:
            self._last_refresh["diagnostics"] = now
            if self.diagnostics.isVisible():
                self.diagnostics.refresh()
            if self.parameters.isVisible():
                self.parameters.refresh_auto()
        if now - self._last_refresh["status"] >= STATUS_PERIOD_S:
            self._last_refresh["status"] = now
            self.update_status()
        self._update_position()
        if drew:
            self.frames_drawn += 1
            self._drawn_times.append(now)
            self._forget_drawn(now)
        return drew

    def _forget_drawn(self, now: float) -> None:
        times = self._drawn_times
        while times and now - times[0] > DISPLAY_FPS_WINDOW_S:
            times.popleft()

    @property
    def display_fps(self) -> float:
        """Display frames drawn per second over the last second: ticks that gave a
        pane (camera or 3D) something new to paint. 0 when nothing new comes."""
        now = time.perf_counter()
        self._forget_drawn(now)
        return len(self._drawn_times) / DISPLAY_FPS_WINDOW_S

    def update_status(self) -> None:
        parts, dropped = [], 0
        for cid in self._core.camera_ids:
            w, h = self._core.camera_resolution(cid)
            snap = self._core.latest_camera(cid)
            fps = f"{snap.fps:.1f} fps" if snap is not None else "– fps"
            flag = "" if snap is None or snap.status == "ok" else f" {snap.status}"
            parts.append(f"{cid} {w}x{h} {fps}{flag}")
            dropped += snap.dropped if snap is not None else 0
        # Only what changed: a text or style set again repaints (and, with a GL view
        # in the window, composes the whole window through OpenGL).
        _set_text(self.cameras_label, "  |  ".join(parts))
        if getattr(self._core, "overloaded", False):
            # The machine does not keep up: say so, with the measured share.
            share = getattr(self._core, "dropped_share", 0.0)
            _set_text(self.dropped_label, f"dropped {dropped} — OVERLOADED ({share:.1%})")
            _set_style(self.dropped_label, "color: #c62828; font-weight: bold;")
        else:
            _set_text(self.dropped_label, f"dropped {dropped}")
            _set_style(self.dropped_label, "")
        _set_text(self.display_label, f"display {self.display_fps:.0f} fps")
        state = state_name(self._core.state)
        if state == "recording":
            _set_text(
                self.recording_label,
                f"● REC {self._core.recorded_frames} frames → {self._core.recording_path}",
            )
            _set_style(self.recording_label, "color: #c62828; font-weight: bold;")
            self._show_capture_time()
        else:
            _set_text(self.recording_label, state)
            _set_style(self.recording_label, "")

    # -------------------------------------------------------------- playback
    def toggle_play(self) -> None:
        if self._core.is_playing:
            self._core.pause()
        else:
            self._core.play()
        self._on_playback_changed()

    def step(self, frames: int = 1) -> None:
        if self._core.is_playing:
            self._core.pause()
        self._guard(lambda: self._core.step(frames))

    def seek(self, index: int) -> None:
        self._guard(lambda: self._core.seek(int(index)))

    def _slider_moved(self, value: int) -> None:
        if self._updating_position or self._core.frame_count is None:
            return
        # Slider and spin box show the same frame at once (not at the next poll).
        self._updating_position = True
        try:
            self.frame_slider.setValue(value)
            self.frame_spin.setValue(value)
        finally:
            self._updating_position = False
        if value != self._core.position:
            self.seek(value)

    def _update_position(self, force: bool = False) -> None:
        count = self._core.frame_count
        position = self._core.position
        if not force and self._shown_position == (count, position):
            return  # the spin box repaints on every setValue/setMaximum, even unchanged
        self._updating_position = True
        try:
            if count is None:
                if self.frame_slider.isEnabled() or self.frame_total.text() != " live ":
                    self.frame_slider.setEnabled(False)
                    self.frame_spin.setEnabled(False)
                    self.frame_total.setText(" live ")
                if position > self.frame_spin.maximum():
                    # Up to the last number of as many digits: a new maximum re-lays
                    # out the spin box and repaints the whole toolbar (3 ms here),
                    # which growing it frame by frame did 30 times a second.
                    self.frame_spin.setMaximum(10 ** len(str(position)) - 1)
                if self.frame_spin.value() != position:
                    self.frame_spin.setValue(position)
            else:
                if self.frame_slider.maximum() != count - 1 or not self.frame_slider.isEnabled():
                    self.frame_slider.setEnabled(True)
                    self.frame_spin.setEnabled(True)
                    self.frame_slider.setRange(0, max(0, count - 1))
                    self.frame_spin.setRange(0, max(0, count - 1))
                    self.frame_total.setText(f" / {count - 1} ")
                if not self.frame_slider.isSliderDown() and self.frame_slider.value() != position:
                    self.frame_slider.setValue(position)
                if not self.frame_spin.hasFocus() and self.frame_spin.value() != position:
                    self.frame_spin.setValue(position)
            held = self.frame_slider.isSliderDown() or self.frame_spin.hasFocus()
            # Looked at again next tick while the user holds the slider or edits the box.
            self._shown_position = None if held else (count, position)
        finally:
            self._updating_position = False

    def _on_playback_changed(self) -> None:
        # Emitted several times a second while playing: change the action only on a
        # real change (setIcon repaints the tool button).
        playing = self._core.is_playing
        if getattr(self, "_shown_playing", None) != playing:
            self._shown_playing = playing
            self.play_action.setText("&Pause" if playing else "&Play")
            self.play_action.setIcon(icon("pause" if playing else "play"))
        self._update_position()

    # ------------------------------------------------------------- recording
    def start_recording(self, path: str | Path | None = None) -> bool:
        """Record to ``path``, or :attr:`recording_file`, or a file asked for. A file
        that exists is never overwritten: the next free ``name_N`` is used."""
        if state_name(self._core.state) == "recording":
            return False
        if path is None and self.recording_file is None:
            chosen = self._ask_recording_file()
            if chosen is None:
                return False
            path = chosen
        target = next_free_path(Path(path) if path is not None else self.recording_file)
        formats = ["csv"] if target.suffix.lower() == ".csv" else ["trc"]
        if self.csv_action.isChecked() and "csv" not in formats:
            formats.append("csv")
        if not self._guard(lambda: self._core.start_recording(target, formats)):
            return False
        self.capture_time_label.setText(" 00:00.000 ")
        self._status_message(f"recording to {target}")
        self.update_status()
        return True

    def _show_capture_time(self) -> None:
        """The status bar's measured capture time of the recording (current or last)."""
        _set_text(self.capture_time_label, f" {_format_duration(self._core.capture_time_s)} ")

    def stop_recording(self) -> str | None:
        path = self._core.stop_recording()
        # The recording's time is final now: shown at once, not when the finished
        # signal (queued from the capture thread) comes through the event loop.
        self._show_capture_time()
        self.update_status()
        return path

    def open_cameras_dialog(self) -> Any:
        """File → Cameras… (non-modal, one instance); returns the dialog."""
        from openmocap_studio.gui.cameras_dialog import CamerasDialog

        dialog = getattr(self, "_cameras_dialog", None)
        if dialog is None:
            dialog = self._cameras_dialog = CamerasDialog(self, core=self._core)
        dialog.show()
        dialog.raise_()
        return dialog

    def toggle_take_recording(self, path: str | Path | None = None) -> bool:
        """Start recording the raw frames into a new (or empty) take folder, asked
        for unless ``path`` is given; a second call stops it. True when recording."""
        if self._core.is_recording_take:
            stats = self._core.stop_take_recording()
            self._on_take_recording_finished(str(stats.path) if stats else "", 0)
            return False
        if path is None:
            chosen = QFileDialog.getExistingDirectory(
                self, "Record the take into (an empty folder)"
            )
            if not chosen:
                return False
            path = chosen
        if not self._guard(lambda: self._core.start_take_recording(path)):
            return False
        self.record_take_action.setText("Stop recording &take")
        self._status_message(f"recording the take into {path}")
        return True

    def _on_take_recording_finished(self, path: str, frames: int) -> None:
        self.record_take_action.setText("Record &take…")
        stats = self._core.take_stats()
        if stats is not None:
            self._status_message(
                f"take: {stats.total_frames} frames written to {stats.path}"
                + (f", {stats.total_dropped} dropped" if stats.total_dropped else "")
            )

    def _ask_recording_file(self) -> Path | None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Record to", "take.trc", "TRC (*.trc);;CSV (*.csv)"
        )
        return Path(path) if path else None

    def _choose_recording_file(self) -> None:
        path = self._ask_recording_file()
        if path is not None:
            self.recording_file = path
            self._status_message(f"recordings go to {path}")

    def _on_recording_finished(self, path: str, frames: int) -> None:
        self._show_capture_time()
        self._status_message(f"recorded {frames} frames to {path}")
        self.update_status()

    def _on_state_changed(self, state: str) -> None:
        recording = state_name(state) == "recording"
        self.record_action.setEnabled(not recording)
        self.stop_record_action.setEnabled(recording)
        self.update_status()

    # ------------------------------------------------------------ algorithms
    def set_stage(self, stage: str, name: str) -> None:
        self._guard(lambda: self._core.set_stage(stage, name))

    def _on_stage_changed(self, stage: str, name: str) -> None:
        action = self.stage_actions.get(stage, {}).get(name)
        if action is not None:
            action.setChecked(True)
        self._status_message(f"{stage}: {name}")

    # ---------------------------------------------------------------- sources
    def _on_source_changed(self) -> None:
        self._rebuild_camera_windows()
        kind = self._core.source_kind
        self.setWindowTitle(f"OpenMoCap Studio — {getattr(kind, 'value', 'no source')}")
        self._update_position()
        self.update_status()

    def _on_names_changed(self) -> None:
        self._status_message(f"{len(self._core.names)} marker names")

    def open_take(self, path: str | Path) -> bool:
        return self._guard(lambda: self._restart(lambda: self._core.open_take(path), play=False))

    def use_synthetic_rig(self, cameras: int, scene: str, fps: float) -> bool:
        return self._guard(
            lambda: self._restart(lambda: self._core.use_synthetic_rig(cameras, scene, fps))
        )

    def _restart(self, change: Callable[[], None], *, play: bool = True) -> None:
        """Stop, change the source, start again: a rig plays, a take waits on frame 0."""
        self._core.stop()
        change()
        self._core.start()
        if play and not self._core.is_playing:
            self._core.play()

    def load_skeleton(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.load_skeleton(path))

    def load_names(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.load_names(path))

    def load_labels(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.load_labels(path))

    def save_labels(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.save_labels(path))

    def load_marker_set(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.load_marker_set(path))

    def save_marker_set(self, path: str | Path) -> bool:
        return self._guard(lambda: self._core.save_marker_set(path))

    def open_rigid_body_dialog(self) -> QDialog:
        """Labelling → Create rigid body… (one, non-modal; lists the names placed in
        the latest frame set each time it is opened)."""
        from openmocap_studio.gui.rigid_body_dialog import RigidBodyDialog

        dialog = getattr(self, "_rigid_body_dialog", None)
        if dialog is None:
            dialog = self._rigid_body_dialog = RigidBodyDialog(self, core=self._core)
        else:
            dialog.reload()
        dialog.show()
        dialog.raise_()
        return dialog

    def _open_take_dialog(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Open take folder")
        if path:
            self.open_take(path)

    def _synthetic_dialog(self) -> None:
        dialog = SyntheticRigDialog(self, cameras=max(2, len(self._core.camera_ids) or 4))
        if dialog.exec() == QDialog.DialogCode.Accepted:
            self.use_synthetic_rig(*dialog.values())

    def _file_dialog(
        self, title: str, filters: str, then: Callable[[str], Any], save: bool = False
    ):
        ask = QFileDialog.getSaveFileName if save else QFileDialog.getOpenFileName
        path, _ = ask(self, title, "", filters)
        if path:
            then(path)

    def _load_skeleton_dialog(self) -> None:
        self._file_dialog("Load skeleton", "BVH (*.bvh);;All files (*)", self.load_skeleton)

    def _load_names_dialog(self) -> None:
        self._file_dialog("Load names", "Text (*.txt);;All files (*)", self.load_names)

    def _load_labels_dialog(self) -> None:
        self._file_dialog("Load labels", "Labels (*.json);;All files (*)", self.load_labels)

    def _save_labels_dialog(self) -> None:
        self._file_dialog("Save labels", "Labels (*.json)", self.save_labels, save=True)

    def _load_marker_set_dialog(self) -> None:
        self._file_dialog(
            "Load marker set", "Marker sets (*.json);;All files (*)", self.load_marker_set
        )

    def _save_marker_set_dialog(self) -> None:
        self._file_dialog(
            "Save marker set", "Marker sets (*.json)", self.save_marker_set, save=True
        )

    def open_calibration(self) -> QDialog:
        """The calibration dialog (one, non-modal: the panes keep running behind it)."""
        dialog = getattr(self, "_calibration_dialog", None)
        if dialog is None:
            from openmocap_studio.gui.calibration_dialog import CalibrationDialog

            dialog = CalibrationDialog(self, core=self._core)
            self._calibration_dialog = dialog
        dialog.show()
        dialog.raise_()
        return dialog

    # --------------------------------------------------------------- helpers
    #: False in tests and scripts: errors go to the status bar only, no dialog.
    error_dialogs = True

    def _guard(self, call: Callable[[], Any]) -> bool:
        """Run ``call``; an InputError goes to the user (status bar + dialog), not a crash."""
        try:
            call()
        except InputError as exc:
            self.show_error(str(exc))
            return False
        return True

    def toggle_stream(self, target: str | None = None) -> None:
        """Start the OSC stream (asking HOST:PORT, 127.0.0.1:9000 by default) or stop it."""
        from PySide6.QtWidgets import QInputDialog

        if self.core.stream_target is not None:
            self.core.stop_stream()
            self.stream_action.setChecked(False)
            self.statusBar().showMessage("OSC stream stopped", 3000)
            return
        if target is None:
            target, ok = QInputDialog.getText(
                self, "Stream OSC", "Send every frame to HOST:PORT", text="127.0.0.1:9000"
            )
            if not ok:
                self.stream_action.setChecked(False)
                return
        try:
            self.core.start_stream(target)
        except InputError as exc:
            self.stream_action.setChecked(False)
            self.show_error(str(exc))
            return
        self.stream_action.setChecked(True)
        self.statusBar().showMessage(f"streaming OSC to {target}", 3000)

    def show_error(self, message: str) -> None:
        self.last_error = message
        self.statusBar().showMessage(f"⚠ {message}", 10000)
        box = getattr(self, "_error_box", None)
        if box is not None and box.isVisible():
            box.setText(message)  # one dialog at a time: a burst of errors does not stack
        elif self.error_dialogs and self.isVisible():
            box = QMessageBox(
                QMessageBox.Icon.Warning,
                "OpenMoCap Studio",
                message,
                QMessageBox.StandardButton.Ok,
                self,
            )
            box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
            box.destroyed.connect(lambda: setattr(self, "_error_box", None))
            self._error_box = box
            box.open()

    def _status_message(self, text: str) -> None:
        self.statusBar().showMessage(text, 5000)

    def about(self) -> None:
        QMessageBox.about(
            self,
            "About OpenMoCap Studio",
            f"<b>OpenMoCap Studio</b> {_version}<p>Open-source optical motion capture: any "
            "number of IR cameras, POI detection, tracking, 3D reconstruction and TRC/CSV "
            "recording.</p><p>A Python port of OpenMoCap (Flam et al., 2009), GPL-3.0.</p>",
        )

    # -------------------------------------------------------------- lifetime
    def _restore_geometry(self) -> None:
        geometry = self._settings.value("main/geometry")
        if isinstance(geometry, QByteArray) and not geometry.isEmpty():
            self.restoreGeometry(geometry)
        else:
            self.resize(1500, 950)
        state = self._settings.value("main/state")
        if isinstance(state, QByteArray) and not state.isEmpty():
            self.restoreState(state)

    def save_geometry(self) -> None:
        self._settings.setValue("main/geometry", self.saveGeometry())
        self._settings.setValue("main/state", self.saveState())
        for sub in self._all_windows():
            self._settings.setValue(f"windows/{sub.objectName()}", sub.geometry())
        self._settings.sync()

    def shutdown(self) -> None:
        """Stop polling, let go of the core's signals, stop the core (joins its threads)."""
        self._timer.stop()
        for view in self.camera_views.values():
            view.close_chooser()
        if self.gl_view is not None:
            self.gl_view.close_chooser()
        self._disconnect_core()
        self._core.stop()

    def closeEvent(self, event: QCloseEvent) -> None:
        self.save_geometry()
        self.shutdown()
        super().closeEvent(event)
