"""The output stage: writes reconstructed frames as they come."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from os import PathLike
from types import TracebackType

from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.registry import Registry


class AbstractOutputWriter(ABC):
    """Writes one Reconstruction per frame set to a file (or stream).

    Writers are incremental: every frame written is readable at once, so a
    killed process keeps what it captured. ``close`` finalises. Usable as a
    context manager.
    """

    name: str = ""
    extension: str = ""

    @abstractmethod
    def open(
        self, path: str | PathLike[str], names: Sequence[str], rate_hz: float, units: str = "mm"
    ) -> None:
        """Start the file with the marker ``names`` (fixed for the file)."""

    @abstractmethod
    def write_frame(self, reconstruction: Reconstruction) -> None:
        """Append one frame; markers not in ``names`` are ignored, missing ones left empty."""

    @abstractmethod
    def close(self) -> None:
        """Finalise (idempotent)."""

    def __enter__(self) -> AbstractOutputWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def skipped_indices(path: object, last_index: int | None, index: int) -> range:
    """The frame indices between the last one written and ``index`` (empty rows a
    file writer fills in); ValueError naming ``path`` when ``index`` does not
    increase. ``last_index`` None: nothing written yet."""
    if last_index is None:
        return range(0)
    if index <= last_index:
        raise ValueError(
            f"{path}: frame {index} after frame {last_index} (frame indices must increase)"
        )
    return range(last_index + 1, index)


WRITERS: Registry[AbstractOutputWriter] = Registry("writer")
