"""What every swappable pipeline stage shares: parameters in a dataclass."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar


@dataclasses.dataclass(frozen=True)
class NoParams:
    """A stage without parameters."""


class Stage:
    """Base of detectors, trackers, reconstructors: ``params`` is a frozen dataclass
    the GUI shows and edits and settings save; :meth:`update_params` changes it live.
    Subclasses set ``Params`` and may validate in ``Params.__post_init__``."""

    name: ClassVar[str] = ""
    Params: ClassVar[type] = NoParams

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        base = self.Params() if params is None else params
        self.params = dataclasses.replace(base, **overrides) if overrides else base

    def update_params(self, **changes: Any) -> None:
        """Replace some parameters (validated by ``Params``); takes effect on the next frame."""
        self.params = dataclasses.replace(self.params, **changes)
        self.on_params_changed()

    def on_params_changed(self) -> None:
        """Hook for stages that cache something derived from the parameters."""
