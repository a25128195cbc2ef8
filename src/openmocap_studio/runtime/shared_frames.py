"""Camera images from the engine's process to the window's through shared memory.

The engine publishes each camera's latest image to the window up to 60 times a
second (four 640x480 images: 1.2 MB a bundle). Through the socket that was a
copy into the pickle, two through the kernel and the buffering of
``multiprocessing``'s reader in the window. Measured per thread over 10 s of a
live window run, back to back with that: the engine's sender 65 → 36 CPU ticks,
its publisher 13 → 28 (the copies into shared memory), the window's receiver
70 → 65 (what is left is pickling the snapshots' small objects). Here each
camera has a ring of
``slots`` images in one shared-memory block; the engine copies a new image into
the next slot and the bundle carries only a :class:`FrameRef` (block, slot,
sequence number); the window copies the image out when the bundle arrives.

A slot is reused ``slots`` publishes later (at 60 Hz and 4 slots: 50 ms), so a
window that reads late must not get a half-overwritten image: each slot's
sequence number is set to -1 before the engine writes it and to the image's
number after, and the reader checks the number before and after its copy
(a seqlock). A late read returns None (the window keeps showing the previous
image) instead of a torn one. This relies on the engine's stores becoming visible
in program order, as x86-64 guarantees; on a weaker memory model a torn image
could rarely be shown (display only: what is captured never goes through here).

Pure Python + numpy: no Qt.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

#: Images in a camera's ring: a slot is rewritten this many publishes later.
DEFAULT_SLOTS = 4

_WRITING = -1
_names = itertools.count()


@dataclass(frozen=True)
class FrameRef:
    """Where a published image is: ``block`` (shared-memory name), ``slot``,
    ``seq`` (its number in that ring), ``shape`` (H, W) and ``dtype`` (a numpy
    dtype string) of the image, ``slots`` in its ring."""

    block: str
    slot: int
    seq: int
    shape: tuple[int, ...]
    dtype: str
    slots: int


def _attach(name: str) -> shared_memory.SharedMemory:
    """Attach to an existing block without this process's resource tracker taking
    it over (before Python 3.13 it would unlink the engine's block when the window
    exits, and warn of a "leak")."""
    try:
        return shared_memory.SharedMemory(name=name, track=False)  # type: ignore[call-arg]
    except TypeError:  # Python < 3.13: no ``track``
        block = shared_memory.SharedMemory(name=name)
        if os.name == "posix":
            from multiprocessing import resource_tracker

            with contextlib.suppress(Exception):
                resource_tracker.unregister(block._name, "shared_memory")  # type: ignore[attr-defined]
        return block


def _layout(slots: int, image_bytes: int) -> tuple[int, int]:
    """A ring's block: ``slots`` int64 sequence numbers, then the ``slots`` images
    of ``image_bytes`` each. Returns (offset of the first image, block size),
    bytes: what the engine creates and the window reads."""
    header = 8 * slots
    return header, header + slots * max(image_bytes, 1)


#: Where POSIX shared memory lives on Linux (a tmpfs: 64 MB in a default Docker
#: container).
SHM_DIR = "/dev/shm"


def _check_room(size: int) -> None:
    """OSError unless ``SHM_DIR`` (when there is one) has room for ``size`` bytes
    more, twice over. A block is created sparse: writing into pages the tmpfs has
    no room for kills the process with SIGBUS instead of raising, so a full
    ``/dev/shm`` must be seen before the block is made (the caller then sends the
    images through the socket)."""
    if not os.path.isdir(SHM_DIR):
        return
    try:
        st = os.statvfs(SHM_DIR)
    except OSError:
        return
    free = st.f_bavail * st.f_frsize
    if free < 2 * size:
        raise OSError(
            f"{SHM_DIR} has {free / 1e6:.1f} MB free, a camera's images need {size / 1e6:.1f} MB"
        )


class FrameRing:
    """One camera's ring of images in shared memory (the engine's side: it creates,
    writes and finally unlinks the block).

    Args:
        shape: ``(H, W)`` (or ``(H, W, C)``) of every image.
        dtype: their dtype (uint8 for a camera).
        slots: images kept (>= 2).
    """

    def __init__(
        self, shape: tuple[int, ...], dtype: np.dtype | str = np.uint8, slots: int = DEFAULT_SLOTS
    ) -> None:
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self.slots = max(2, int(slots))
        self.image_bytes = int(np.prod(self.shape)) * self.dtype.itemsize
        header, size = _layout(self.slots, self.image_bytes)
        _check_room(size)
        name = f"omc{os.getpid()}_{next(_names)}"
        self._block = shared_memory.SharedMemory(name=name, create=True, size=size)
        self.name = self._block.name
        self._seqs = np.ndarray((self.slots,), np.int64, self._block.buf, 0)
        self._seqs[:] = _WRITING
        self._images = np.ndarray((self.slots, *self.shape), self.dtype, self._block.buf, header)
        self._next = 0

    def fits(self, image: np.ndarray) -> bool:
        """Whether ``image`` has this ring's shape and dtype."""
        return image.shape == self.shape and image.dtype == self.dtype

    def write(self, image: np.ndarray) -> FrameRef:
        """Copy ``image`` (this ring's shape and dtype) into the next slot."""
        seq = self._next
        self._next += 1
        slot = seq % self.slots
        self._seqs[slot] = _WRITING
        self._images[slot] = image
        self._seqs[slot] = seq
        return FrameRef(self.name, slot, seq, self.shape, self.dtype.str, self.slots)

    def close(self) -> None:
        """Unmap and remove the block (readers keep their own mapping until they
        close it). Idempotent."""
        if self._block is None:
            return
        del self._seqs, self._images  # views into the mapping: released before close()
        block, self._block = self._block, None
        with contextlib.suppress(BufferError, OSError):
            block.close()
        with contextlib.suppress(FileNotFoundError, OSError):
            block.unlink()


class FrameReader:
    """The window's side: copies images out of the engine's rings by
    :class:`FrameRef`, attaching to each block once, and letting go of a source's
    block when that source's images move to another (a ring made anew)."""

    def __init__(self) -> None:
        self._blocks: dict[str, shared_memory.SharedMemory] = {}
        self._block_of: dict[str, str] = {}  # source (camera id) → its block

    def read(self, ref: FrameRef, source: str | None = None) -> np.ndarray | None:
        """A copy of the image ``ref`` names, or None when it was overwritten
        already (the engine has published ``slots`` newer ones) or its block is
        gone. ``source`` (a camera id): whose image it is; the block that source
        read from before is closed when no source reads from it any more."""
        if source is not None:
            self._move(source, ref.block)
        block = self._blocks.get(ref.block)
        if block is None:
            try:
                block = _attach(ref.block)
            except (FileNotFoundError, OSError, ValueError):
                return None
            self._blocks[ref.block] = block
        dtype = np.dtype(ref.dtype)
        n_bytes = int(np.prod(ref.shape)) * dtype.itemsize
        slots = ref.slots
        header, size = _layout(slots, n_bytes)
        if not 0 <= ref.slot < slots or block.size < size:
            return None
        seqs = np.ndarray((slots,), np.int64, block.buf, 0)
        if seqs[ref.slot] != ref.seq:
            return None
        src = np.ndarray(ref.shape, dtype, block.buf, header + ref.slot * n_bytes)
        image = src.copy()
        ok = seqs[ref.slot] == ref.seq
        del seqs, src
        return image if ok else None

    @property
    def attached(self) -> set[str]:
        """The names of the blocks this reader holds open."""
        return set(self._blocks)

    def _move(self, source: str, block: str) -> None:
        old = self._block_of.get(source)
        if old == block:
            return
        self._block_of[source] = block
        if old in self._blocks and old not in self._block_of.values():
            self._close(old)

    def close(self) -> None:
        """Close every block this reader attached. Idempotent."""
        for name in list(self._blocks):
            self._close(name)

    def _close(self, name: str) -> None:
        block = self._blocks.pop(name)
        with contextlib.suppress(BufferError, OSError):
            block.close()
