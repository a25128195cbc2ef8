"""POI (marker blob) detection.

The package itself imports nothing heavy, so that the command line can read the
detector's parameters (``params``) before numpy is loaded; ``DETECTORS`` and
``AbstractPOIDetector`` load on first use.
"""

from __future__ import annotations

from typing import Any

__all__ = ["DETECTORS", "AbstractPOIDetector"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from openmocap_studio.pipeline.detection import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
