"""The calibrators' errors (light: no numpy, so that their parameters can raise them
while the command line is built)."""

from __future__ import annotations

from openmocap_studio.errors import InputError


class CalibrationError(InputError):
    """The observations cannot give a trustworthy calibration (too few samples, a
    degenerate layout, no overlap...), or a calibrator's parameter is invalid. The
    message says what to do (wave more here, show the L-frame); the CLI exits with
    code 2 as for other bad input."""


class CalibrationCancelled(RuntimeError):
    """The progress callback returned False."""
