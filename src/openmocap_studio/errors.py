"""Errors the user can act on.

``InputError`` is bad input (a file, an option, a value): the CLI prints its
one-line message and exits with code 2. Anything else is an internal error.
"""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """Bad input, with the file or option it came from and what is wrong.

    ``str(err)`` is one line: ``"<source>: <problem>"`` (or just the problem
    when there is no source).
    """

    def __init__(self, problem: str, source: str | PathLike[str] | None = None) -> None:
        self.problem = problem.strip().replace("\n", " ")
        self.source = None if source is None else str(source)
        super().__init__(self.problem if self.source is None else f"{self.source}: {self.problem}")
