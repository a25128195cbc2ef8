"""Small helpers every widget of the studio shares: the default core, icons, state names."""

from __future__ import annotations

import contextlib
import warnings
from typing import Any

from PySide6.QtCore import QCoreApplication, Qt
from PySide6.QtGui import QIcon

#: The stages the studio can switch and tune, in pipeline order, with their menu titles.
STAGES: tuple[tuple[str, str], ...] = (
    ("detector", "Detector"),
    ("tracker", "Tracker"),
    ("reconstructor", "Reconstruction"),
    ("capture", "3D feedback"),
)


_STUDIO_CORE: Any = None


def use_studio_core(core: Any) -> None:
    """Make ``core`` (the studio's RemoteCore, or None again) what widgets made
    without one use."""
    global _STUDIO_CORE
    _STUDIO_CORE = core


def default_core() -> Any:
    """The studio's core: the one :func:`use_studio_core` set (the window's engine
    process), else ``MocapCore.instance()`` (imported here so the GUI modules load
    without the runtime)."""
    if _STUDIO_CORE is not None:
        return _STUDIO_CORE
    from openmocap_studio.runtime.core import MocapCore

    return MocapCore.instance()


def state_name(state: object) -> str:
    """``"idle" | "live" | "recording"`` from a CoreState or its value."""
    return str(getattr(state, "value", state))


def icon(name: str) -> QIcon:
    """The studio's SVG icon ``resources/icons/<name>.svg`` (an empty icon if missing)."""
    from openmocap_studio.runtime.semantics import resource_path

    path = resource_path(f"icons/{name}.svg")
    return QIcon(str(path)) if path.is_file() else QIcon()


def safe_disconnect(signal: Any, slot: Any) -> None:
    """Disconnect ``slot`` from ``signal``; ignore an already-gone connection or object."""
    # PySide6 warns (RuntimeWarning) instead of raising for a slot not connected.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with contextlib.suppress(RuntimeError, TypeError):
            signal.disconnect(slot)


def prepare_qt() -> None:
    """Application attributes to set before the QApplication exists.

    GL contexts share resources: pyqtgraph caches one compiled shader program per
    GL item class, so a second GL view (a reopened window, the next test) must see
    the first one's programs."""
    QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
