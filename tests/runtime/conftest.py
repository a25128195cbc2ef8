"""Runtime fixtures: every test ends with the core stopped and no thread left over."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from openmocap_studio.runtime.core import MocapCore


@pytest.fixture(autouse=True)
def no_leftover_threads() -> Iterator[None]:
    """Fail a test that leaves a thread running after the core was reset."""
    before = set(threading.enumerate())
    yield
    MocapCore.reset_instance()
    deadline = time.monotonic() + 3.0
    while True:
        left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not left, f"threads still running after the test: {[t.name for t in left]}"


def _wait_until(predicate, timeout: float = 20.0, what: str = "condition") -> None:
    """Poll ``predicate`` (no Qt event loop needed: the runtime's threads are plain)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


@pytest.fixture
def wait_until():
    """``wait_until(predicate, timeout=20, what=...)``: poll without a Qt event loop
    (the runtime's threads are plain threads)."""
    return _wait_until


@pytest.fixture
def core() -> MocapCore:
    return MocapCore.instance()


@pytest.fixture
def lockstep_rig(core: MocapCore) -> MocapCore:
    """4 synthetic cameras round the walker, lockstep (deterministic), unstarted,
    named by the true clicks at frame 0 (tests of the rest of the engine; the
    rig's own labelling with no clicks has tests of its own)."""
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False, clicks=True)
    return core


def process_trc_bytes(take_dir: Path, out: Path) -> bytes:
    """What ``openmocap-studio process`` writes for a rendered take (the same calls as
    commands/process.py): the reference a live recording is compared with."""
    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.labels_file import read_labels
    from openmocap_studio.io.take import read_take
    from openmocap_studio.io.trc import TrcWriter
    from openmocap_studio.pipeline.runner import run_take, session_names

    take = read_take(take_dir)
    calibration = read_calibration(take_dir / "calibration.json")
    labels = read_labels(take_dir / "labels.json")
    writer = TrcWriter()
    writer.open(out, session_names(labels), take.fps, calibration.units)
    try:
        run_take(take, calibration, labels, [writer])
    finally:
        writer.close()
    return out.read_bytes()


@pytest.fixture
def process_bytes():
    """:func:`process_trc_bytes` (``process_bytes(take_dir, out) -> bytes``)."""
    return process_trc_bytes
