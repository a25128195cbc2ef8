"""Messages between the capture engine's process and the window's, images out of band.

The engine sends the window a bundle of camera snapshots up to 60 times a second:
four 640x480 images are 1.2 MB. ``Connection.send`` pickles a message into one
``bytes`` (protocol 4 copies every array into it) while holding the interpreter
lock; profiled in the engine of a live window run (py-spy ``--gil``), that copy
was 11 % of the time any engine thread held the lock, beside the capture thread
(42 %) and the camera threads (40 %). Here a message is pickled with protocol 5:
the pickle holds the small object graph, and every contiguous array's memory is
written to the socket as it is (``os.write`` releases the lock while the kernel
copies) and read on the other side into a buffer of its own (so the arrays come
out writable, as an in-band pickle gives them).

On the wire, one message is ``1 + n`` ``send_bytes`` frames: a head (``n``, the
sizes of the ``n`` buffers, then the pickle), then each buffer. Pure Python: no Qt.
"""

from __future__ import annotations

import pickle
import struct
from typing import Any

_COUNT = struct.Struct("<I")
_SIZE = struct.Struct("<Q")


def send_message(connection: Any, message: Any) -> None:
    """Pickle ``message`` and send it over ``connection`` (a
    ``multiprocessing.connection.Connection``), its contiguous arrays out of band.
    Raises what pickling raises (nothing is sent then) and the connection's
    ``OSError`` / ``BrokenPipeError``."""
    buffers: list[pickle.PickleBuffer] = []
    payload = pickle.dumps(message, protocol=5, buffer_callback=buffers.append)
    views = [b.raw() for b in buffers]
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
