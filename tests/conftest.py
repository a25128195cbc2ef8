"""Shared fixtures. GUI tests run under Xvfb (pytest-xvfb); core tests need no display."""

from __future__ import annotations

import gc
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
DATA = TESTS / "data"
# The project's shared data folder sits beside the checkout in development; a
# fresh clone has none, so tests that read it skip.
SHARED_DATA = TESTS.parent.parent / "shared" / "data"


@pytest.hookimpl(trylast=True)
def pytest_configure(config: pytest.Config) -> None:
    # After pytest-xvfb's own configure has set DISPLAY (when Xvfb is available): Qt
    # must use xcb there (GL needs it); without a display, offscreen.
    os.environ["QT_QPA_PLATFORM"] = "xcb" if os.environ.get("DISPLAY") else "offscreen"


@pytest.fixture(autouse=True)
def collect_garbage_on_the_main_thread() -> Iterator[None]:
    """Collect a test's garbage here, after it: Qt objects left in reference cycles
    must be destroyed on the GUI thread. Left to Python's collector, they may be
    destroyed on whatever worker thread triggers a collection next, which
    deadlocks Qt (a QMenu deleted by a camera thread while the main thread builds
    menus: seen in CI)."""
    yield
    gc.collect()


@pytest.fixture
def data_dir() -> Path:
    """tests/data: small files copied into the project (with their source line)."""
    return DATA


@pytest.fixture
def shared_data() -> Path:
    """../shared/data, or skip when this checkout has none."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not beside this checkout")
    return SHARED_DATA
