"""The engine → window message framing: arrays out of band, the same objects back."""

from __future__ import annotations

import pickle
import threading
from dataclasses import dataclass
from multiprocessing import Pipe

import numpy as np
import pytest

from openmocap_studio.runtime.wire import recv_message, send_message


@dataclass
class _Snap:
    index: int
    image: np.ndarray
    points: np.ndarray


def _roundtrip(message: object) -> object:
    a, b = Pipe()
    got: list[object] = []
    # A 1.2 MB message is larger than a socket's buffer: read while it is written.
    reader = threading.Thread(target=lambda: got.append(recv_message(b)))
    reader.start()
    send_message(a, message)
    reader.join(10.0)
    a.close()
    b.close()
    return got[0]


def test_a_bundle_of_images_comes_back_equal_and_writable() -> None:
    rng = np.random.default_rng(0)
    images = {f"cam{i}": rng.integers(0, 256, (480, 640), dtype=np.uint8) for i in range(4)}
    strided = np.arange(60.0).reshape(6, 10)[:, ::3]  # not contiguous: pickled in band
    message = (
        "bundle",
        {cid: _Snap(i, im, rng.normal(size=(18, 2))) for i, (cid, im) in enumerate(images.items())},
        strided,
        np.zeros((0, 3)),
    )
    kind, snaps, back_strided, empty = _roundtrip(message)  # type: ignore[misc]
    assert kind == "bundle"
    for i, (cid, image) in enumerate(images.items()):
        assert snaps[cid].index == i
        assert snaps[cid].image.dtype == np.uint8
        np.testing.assert_array_equal(snaps[cid].image, image)
        np.testing.assert_array_equal(snaps[cid].points, message[1][cid].points)
        assert snaps[cid].image.flags.writeable
    np.testing.assert_array_equal(back_strided, strided)
    assert empty.shape == (0, 3)


def test_messages_keep_their_order_and_a_closed_pipe_is_eof() -> None:
    a, b = Pipe()
    for k in range(5):
        send_message(a, ("event", "n", (k, np.full(3, k))))
    a.close()
    for k in range(5):
        kind, name, (n, arr) = recv_message(b)
        assert (kind, name, n) == ("event", "n", k)
        np.testing.assert_array_equal(arr, [k, k, k])
    with pytest.raises(EOFError):
        recv_message(b)


def test_a_value_that_cannot_be_pickled_sends_nothing() -> None:
    a, b = Pipe()
    with pytest.raises((TypeError, AttributeError, pickle.PicklingError)):
        send_message(a, ("reply", 1, True, lambda: None))
    send_message(a, ("reply", 2, True, None))
    assert recv_message(b) == ("reply", 2, True, None)
