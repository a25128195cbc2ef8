"""Building the command line is light: ``--help`` / ``--version`` import no heavy library.

The parser of every command is declared in its module under openmocap_studio.commands,
which imports numpy, OpenCV, SciPy, numba, Qt and the pipeline only in the functions
that do the work. Checked in a fresh interpreter (what a module imports, not how long
it takes).
"""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "cv2", "numba", "PySide6")

SCRIPT = """
import contextlib, io, sys
import openmocap_studio.cli as cli

argv = sys.argv[1:]
out = io.StringIO()
code = None
with contextlib.redirect_stdout(out):
    if argv:
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code
    else:
        cli.build_parser()
heavy = sorted({{m.split(".")[0] for m in sys.modules}} & set({heavy!r}))
print(repr((code, heavy, out.getvalue())))
"""


def _run(*argv: str) -> tuple[object, list[str], str]:
    r = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(heavy=HEAVY), *argv],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return ast.literal_eval(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "argv",
    [
        (),  # build_parser() alone
        ("--version",),
        ("--help",),
        ("synth", "--help"),
        ("process", "--help"),
        ("calibrate", "--help"),
        ("calibrate", "wand", "--help"),
        ("calibrate", "de", "--help"),
        ("calibrate", "chessboard", "--help"),
        ("clean", "--help"),
        ("export", "--help"),
        ("node", "--help"),
        ("keys", "--help"),
    ],
    ids=lambda a: " ".join(a) or "build_parser",
)
def test_the_parser_imports_no_heavy_library(argv: tuple[str, ...]) -> None:
    code, heavy, out = _run(*argv)
    assert heavy == [], f"{' '.join(argv) or 'build_parser()'} imported {heavy}"
    if argv:
        assert code == 0 and out.strip()


def test_version_prints_the_package_version() -> None:
    from openmocap_studio import __version__

    code, _, out = _run("--version")
    assert (code, out) == (0, f"openmocap-studio {__version__}\n")


def test_processing_a_take_does_not_import_scipy_optimize_up_front() -> None:
    """``process`` builds a labeller for every take; scipy.optimize (~0.5 s of
    start-up) comes in only with the first assignment that needs it."""
    code = (
        "import sys\n"
        "from openmocap_studio.pipeline.labelling import labeller, tracks3d\n"
        "from openmocap_studio.pipeline.tracking import association\n"
        "print('scipy.optimize' in sys.modules)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert r.stdout.strip().splitlines()[-1] == "False"
