"""Camera images through shared memory: what is read is what was written, or None."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest

from openmocap_studio.runtime.shared_frames import FrameReader, FrameRing


def _image(k: int) -> np.ndarray:
    return np.full((48, 64), k, np.uint8) + np.arange(64, dtype=np.uint8)


def test_an_image_comes_back_as_written_until_its_slot_is_reused() -> None:
    ring, reader = FrameRing((48, 64), slots=3), FrameReader()
    try:
        refs = [ring.write(_image(k)) for k in range(3)]
        for k, ref in enumerate(refs):
            np.testing.assert_array_equal(reader.read(ref), _image(k))
        newer = ring.write(_image(3))  # reuses refs[0]'s slot
        assert newer.slot == refs[0].slot
        assert reader.read(refs[0]) is None  # too late: never another image
        np.testing.assert_array_equal(reader.read(newer), _image(3))
        copy = reader.read(refs[1])
        assert copy is not None and copy.flags.writeable
        copy[:] = 0  # a copy: the ring is not written through it
        np.testing.assert_array_equal(reader.read(refs[1]), _image(1))
    finally:
        reader.close()
        ring.close()


def test_a_slot_being_written_is_not_read() -> None:
    ring, reader = FrameRing((4, 5), slots=2), FrameReader()
    try:
        ref = ring.write(np.ones((4, 5), np.uint8))
        ring._seqs[ref.slot] = -1  # the engine is copying into it at this moment
        assert reader.read(ref) is None
    finally:
        reader.close()
        ring.close()


def test_a_camera_whose_ring_is_made_anew_lets_go_of_the_old_block() -> None:
    """A change of resolution makes a camera a new ring: the window's reader closes
    the old block (its memory is freed once the engine unlinked it), not the other
    cameras' blocks."""
    old, other, new = FrameRing((4, 5)), FrameRing((4, 5)), FrameRing((8, 10))
    reader = FrameReader()
    try:
        assert reader.read(old.write(np.ones((4, 5), np.uint8)), "cam0") is not None
        assert reader.read(other.write(np.ones((4, 5), np.uint8)), "cam1") is not None
        assert reader.attached == {old.name, other.name}
        assert reader.read(new.write(np.ones((8, 10), np.uint8)), "cam0") is not None
        assert reader.attached == {new.name, other.name}
    finally:
        reader.close()
        for ring in (old, other, new):
            ring.close()


def test_a_gone_or_inconsistent_block_reads_none() -> None:
    ring, reader = FrameRing((4, 5)), FrameReader()
    ref = ring.write(np.ones((4, 5), np.uint8))
    ring.close()  # the engine ended
    assert reader.read(ref) is None
    assert reader.read(replace(ref, block="omc-no-such-block")) is None
    reader.close()
    ring2 = FrameRing((4, 5), slots=2)
    try:
        good = ring2.write(np.ones((4, 5), np.uint8))
        assert reader.read(replace(good, slot=5)) is None
        assert reader.read(replace(good, shape=(400, 500))) is None  # beyond the block
    finally:
        reader.close()
        ring2.close()


def test_fits_and_dtype() -> None:
    ring, reader = FrameRing((3, 4, 3), np.uint16), FrameReader()
    try:
        image = np.arange(36, dtype=np.uint16).reshape(3, 4, 3) * 1000
        assert (
            ring.fits(image)
            and not ring.fits(image[..., 0])
            and not ring.fits(image.astype(np.uint8))
        )
        back = reader.read(ring.write(image))
        assert back is not None and back.dtype == np.uint16
        np.testing.assert_array_equal(back, image)
    finally:
        reader.close()
        ring.close()


@pytest.mark.skipif(not os.path.isdir("/dev/shm"), reason="POSIX shared memory in /dev/shm")
def test_closing_the_ring_removes_its_block() -> None:
    ring = FrameRing((4, 5))
    path = f"/dev/shm/{ring.name.lstrip('/')}"
    assert os.path.exists(path)
    reader = FrameReader()
    assert reader.read(ring.write(np.zeros((4, 5), np.uint8))) is not None
    reader.close()  # the window's close leaves the block to its owner
    assert os.path.exists(path)
    ring.close()
    ring.close()  # idempotent
    assert not os.path.exists(path)


def test_a_full_shared_memory_folder_is_refused_before_the_block_is_made(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A block is sparse: writing into a full tmpfs would kill the engine with
    SIGBUS, so a ring that does not fit is an OSError up front (the publisher then
    sends the images through the socket)."""
    import openmocap_studio.runtime.shared_frames as sf

    class Full:
        f_bavail, f_frsize = 10, 4096  # 40 kB free

    monkeypatch.setattr(sf.os.path, "isdir", lambda p: True)
    monkeypatch.setattr(sf.os, "statvfs", lambda p: Full())
    with pytest.raises(OSError, match="MB free"):
        FrameRing((480, 640))
    FrameRing((4, 5)).close()  # 4 small slots fit in 40 kB twice over
