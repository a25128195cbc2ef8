"""A background worker for the dialogs: one function run off the GUI thread, with
progress and cancel (the calibration dialog's detection and calibration, the
export dialog's export).

The work is ``fn(progress)``; ``progress(fraction 0..1, cost=NaN) -> keep going``
emits :attr:`Worker.progressed` and returns False once :meth:`Worker.cancel` was
called. Work whose own callback cannot stop it by returning False (it ignores the
return value) wraps it with :func:`raising_progress`. Exactly one of
``succeeded(result)``, ``failed(message)`` or ``cancelled()`` is emitted at the end.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, QThread, Signal

from openmocap_studio.errors import InputError

#: ``progress(fraction, cost=NaN) -> keep going``.
Progress = Callable[..., bool]


class WorkCancelled(Exception):
    """Raised inside the work to stop it once Cancel was asked for."""


def raising_progress(progress: Progress) -> Callable[[float], None]:
    """A ``progress(fraction)`` callback that raises :class:`WorkCancelled` when
    ``progress`` says to stop (for work that ignores its callback's return value)."""

    def report(fraction: float) -> None:
        if not progress(fraction):
            raise WorkCancelled

    return report


class Worker(QThread):
    """Runs ``fn(progress)`` off the GUI thread.

    Args:
        fn: the work; gets the progress callback, returns the result.
        parent: the owning QObject (the dialog).
        cancelled_by: exception types the work raises when its progress callback
            returned False (e.g. CalibrationCancelled); reported as ``cancelled``.
            :class:`WorkCancelled` always is.
    """

    progressed = Signal(float, float)  # fraction 0..1, cost (NaN: none)
    succeeded = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(
        self,
        fn: Callable[[Progress], Any],
        parent: QObject | None = None,
        *,
        cancelled_by: tuple[type[BaseException], ...] = (),
    ) -> None:
        super().__init__(parent)
        self._fn = fn
        self._cancelled_by = (WorkCancelled, *cancelled_by)
        self._stop = threading.Event()

    def cancel(self) -> None:
        """Ask the work to stop (it does at its next progress report)."""
        self._stop.set()

    @property
    def cancel_requested(self) -> bool:
        return self._stop.is_set()

    def progress(self, fraction: float, cost: float = math.nan) -> bool:
        """Report progress (from the worker thread); False once cancelled."""
        self.progressed.emit(float(fraction), float(cost))
        return not self._stop.is_set()

    def run(self) -> None:
        try:
            result = self._fn(self.progress)
        except self._cancelled_by:
            self.cancelled.emit()
        except InputError as exc:
            self.failed.emit(str(exc))
        except Exception as exc:  # a worker must report, never die silently
            self.failed.emit(f"{type(exc).__name__}: {exc}")
        else:
            self.succeeded.emit(result)
