"""The engine, its process façade and the GUI tests' stand-in all provide what
the widgets use (runtime/core_api.py)."""

from __future__ import annotations

import pytest

from openmocap_studio.runtime.core import MocapCore
from openmocap_studio.runtime.core_api import StudioCore, missing_members
from openmocap_studio.runtime.remote_core import RemoteCore


def test_the_protocol_names_signals_and_methods():
    names = set(StudioCore.__annotations__) | {n for n in vars(StudioCore) if n[0] != "_"}
    assert {"labelsChanged", "latest_camera", "seek", "take_stats"} <= names


@pytest.mark.parametrize("core_type", [MocapCore, RemoteCore])
def test_engine_and_its_facade_provide_the_protocol(core_type: type):
    assert missing_members(core_type) == []


def test_the_gui_tests_stand_in_provides_it_too():
    pytest.importorskip("PySide6")
    from tests.gui.fakes import FakeCore

    assert missing_members(FakeCore) == []
