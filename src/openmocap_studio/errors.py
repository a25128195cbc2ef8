"""Errors the user can act on.

``InputError`` is bad input (a file, an option, a value): the CLI prints its
one-line message and exits with code 2. Anything else is an internal error.
``DamagedFrameError`` (an InputError) is a take's frame file that cannot be
decoded: readers of a take treat it as a dropped frame unless told to be strict.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path


class InputError(ValueError):
    """Bad input, with the file or option it came from and what is wrong.

    ``str(err)`` is one line: ``"<source>: <problem>"`` (or just the problem
    when there is no source).
    """

    def __init__(self, problem: str, source: str | PathLike[str] | None = None) -> None:
        self.problem = problem.strip().replace("\n", " ")
        self.source = None if source is None else str(source)
        super().__init__(self.problem if self.source is None else f"{self.source}: {self.problem}")


class DamagedFrameError(InputError):
    """A frame file that exists but cannot be decoded (truncated, corrupt).

    The take format says such a frame is a *dropped* frame (file-formats.md §1):
    readers of a take warn (:attr:`warning`) and carry on without it, unless the
    user asked for ``--strict``; then it is bad input like any other (exit 2).
    A frame of the wrong size or bit depth is not damaged: it is a plain
    :class:`InputError` (the take is inconsistent).

    Attributes:
        path: the frame file.
        reason: why it cannot be decoded (``"truncated: ..."``, ``"empty file"``...).
        camera_id, index: the take's camera and frame, when read as a take frame.
    """

    def __init__(
        self,
        reason: str,
        path: str | PathLike[str],
        camera_id: str | None = None,
        index: int | None = None,
    ) -> None:
        self.reason = reason.strip().replace("\n", " ")
        self.path = Path(path)
        self.camera_id = camera_id
        self.index = index
        super().__init__(f"cannot be decoded ({self.reason})", path)

    @property
    def warning(self) -> str:
        """The one-line warning readers print on stderr for it."""
        return f"warning: {self.source}: {self.problem}, treated as a dropped frame"
