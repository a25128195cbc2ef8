"""Messages between the capture engine's process and the window's, big arrays out of band.

The engine sends the window a bundle of camera snapshots up to 60 times a second.
``Connection.send`` pickles a message into one ``bytes`` (protocol 4 copies every
array into it) while holding the interpreter lock; profiled in the engine of a
live window run (py-spy ``--gil``), that was 11 % of the time any engine thread
held the lock when the bundles carried four 640x480 images each (they go through
shared memory now: runtime/shared_frames.py). Here a message is pickled with
protocol 5: the object graph and the small arrays in the pickle, and every
contiguous array of :data:`OUT_OF_BAND_BYTES` or more written to the socket as
it is (``os.write`` releases the lock while the kernel copies) and read on the
other side into a buffer of its own (so it comes out writable, as an in-band
pickle gives it).

On the wire, one message is ``1 + n`` ``send_bytes`` frames: a head (``n``, the
sizes of the ``n`` buffers, then the pickle), then each buffer. Pure Python: no Qt.
"""

from __future__ import annotations

import pickle
import struct
from typing import Any

#: Arrays this large (bytes) or larger go out of band; smaller ones (a camera's
#: POIs, a frame set's points: dozens per bundle) stay in the pickle, where they
#: cost a copy instead of a socket frame each.
OUT_OF_BAND_BYTES = 64 * 1024

_COUNT = struct.Struct("<I")
_SIZE = struct.Struct("<Q")


def send_message(connection: Any, message: Any) -> None:
    """Pickle ``message`` and send it over ``connection`` (a
    ``multiprocessing.connection.Connection``), its contiguous arrays of
    :data:`OUT_OF_BAND_BYTES` or more out of band.
    Raises what pickling raises (nothing is sent then) and the connection's
    ``OSError`` / ``BrokenPipeError``."""
    views: list[memoryview] = []

    def out_of_band(buffer: pickle.PickleBuffer) -> bool:
        view = buffer.raw()
        if view.nbytes < OUT_OF_BAND_BYTES:
            return True  # in the pickle: a frame of its own costs more than the copy
        views.append(view)
        return False

    payload = pickle.dumps(message, protocol=5, buffer_callback=out_of_band)
    head = _COUNT.pack(len(views)) + b"".join(_SIZE.pack(v.nbytes) for v in views)
    connection.send_bytes(head + payload)
    for view in views:
        connection.send_bytes(view)


def recv_message(connection: Any) -> Any:
    """The next message :func:`send_message` sent over ``connection``. Raises
    ``EOFError`` / ``OSError`` when the connection is closed, and what unpickling
    raises for a message this side cannot rebuild (its frames are all read first,
    so the next message is read whole)."""
    head = connection.recv_bytes()
    (count,) = _COUNT.unpack_from(head, 0)
    offset = _COUNT.size
    buffers = []
    for _ in range(count):
        (size,) = _SIZE.unpack_from(head, offset)
        offset += _SIZE.size
        buffer = bytearray(size)
        if size:
            connection.recv_bytes_into(buffer)
        else:
            connection.recv_bytes()
        buffers.append(buffer)
    return pickle.loads(memoryview(head)[offset:], buffers=buffers)
