"""The core layers (model, io, pipeline, cameras, runtime) must not import Qt or OpenGL."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import openmocap_studio

CORE = ("model", "io", "pipeline", "cameras", "runtime")
FORBIDDEN = ("PySide6", "shiboken6", "pyqtgraph", "OpenGL")


def core_modules() -> list[str]:
    names = ["openmocap_studio", "openmocap_studio.errors", "openmocap_studio.registry"]
    for info in pkgutil.walk_packages(openmocap_studio.__path__, "openmocap_studio."):
        if info.name.split(".")[1] in CORE:
            names.append(info.name)
    return names


def test_core_modules_import_no_qt() -> None:
    modules = core_modules()
    assert len(modules) > 10
    # A fresh interpreter, so nothing imported by other tests hides a leak.
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"core imports Qt/GL: {out.stdout.strip()}"
