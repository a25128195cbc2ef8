"""gui/worker.py: the dialogs' background worker (result, failure, cancel, progress)."""

from __future__ import annotations

import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.gui.worker import WorkCancelled, Worker, raising_progress

pytestmark = pytest.mark.gui


class Stop(Exception):
    """A work's own "cancelled" exception (like CalibrationCancelled)."""


def _run(qtbot, worker: Worker) -> dict[str, object]:
    """Start ``worker``, wait for it, and return what it reported."""
    seen: dict[str, object] = {"progress": []}
    worker.progressed.connect(lambda f, c: seen["progress"].append((f, c)))
    worker.succeeded.connect(lambda r: seen.setdefault("succeeded", r))
    worker.failed.connect(lambda m: seen.setdefault("failed", m))
    worker.cancelled.connect(lambda: seen.setdefault("cancelled", True))
    with qtbot.waitSignal(worker.finished, timeout=10000):
        worker.start()
    qtbot.waitUntil(lambda: len(seen) > 1)  # the queued end signal reached the GUI thread
    worker.wait()
    return seen


def test_result_and_progress(qtbot) -> None:
    def work(progress):
        assert progress(0.5, 2.0) and progress(1.0)
        return "done"

    seen = _run(qtbot, Worker(work))
    assert seen["succeeded"] == "done"
    assert seen["progress"][0] == (0.5, 2.0) and seen["progress"][1][0] == 1.0


@pytest.mark.parametrize(
    ("error", "message"),
    [(InputError("no samples", "wand"), "wand: no samples"), (KeyError("x"), "KeyError: 'x'")],
)
def test_a_failure_is_reported_as_a_message(qtbot, error: Exception, message: str) -> None:
    def work(progress):
        raise error

    assert _run(qtbot, Worker(work))["failed"] == message


def test_cancel_stops_work_that_asks_and_work_that_raises(qtbot) -> None:
    def polite(progress):  # stops when progress returns False, with its own exception
        worker.cancel()  # as the Cancel button does while it runs
        if not progress(0.1):
            raise Stop
        return "not cancelled"

    worker = Worker(polite, cancelled_by=(Stop,))
    seen = _run(qtbot, worker)
    assert seen.get("cancelled") is True and "succeeded" not in seen

    def exporting(progress):  # ignores its callback's return value: raising_progress
        report = raising_progress(progress)
        worker2.cancel()
        report(0.5)
        return "not cancelled"

    worker2 = Worker(exporting)
    seen = _run(qtbot, worker2)
    assert seen.get("cancelled") is True and "succeeded" not in seen
    with pytest.raises(WorkCancelled):
        raising_progress(lambda fraction: False)(0.2)
