"""Recording writers behind a bounded queue: the capture never waits for a slow disk
(until the queue is full), nothing queued is lost, errors reach the owner."""

from __future__ import annotations

import threading
import time

import pytest

from openmocap_studio.runtime.writer_queue import QueuedWriter


class SlowWriter:
    def __init__(self, delay_s: float = 0.0, fail_at: int | None = None) -> None:
        self.rows: list[int] = []
        self.closed = False
        self.delay_s = delay_s
        self.fail_at = fail_at
        self.gate = threading.Event()
        self.gate.set()
        self.rows_written = 0

    def write_frame(self, rec: int) -> None:
        self.gate.wait()
        time.sleep(self.delay_s)
        if rec == self.fail_at:
            raise OSError("disk full")
        self.rows.append(rec)
        self.rows_written += 1

    def close(self) -> None:
        self.closed = True


def test_frames_are_written_in_order_after_a_stall_and_none_is_lost() -> None:
    inner = SlowWriter()
    inner.gate.clear()  # the disk stalls
    behind: list[int] = []
    writer = QueuedWriter(inner, max_frames=100, on_behind=behind.append)
    for i in range(80):
        writer.write_frame(i)  # returns at once although nothing is written
    assert inner.rows == [] and writer.frames == 80 and writer.queued >= 79
    assert behind and behind[0] == 50  # told once, at the high-water mark
    inner.gate.set()
    writer.close()
    assert inner.rows == list(range(80)) and inner.closed
    assert writer.rows_written == 80  # the wrapped writer's attributes show through


def test_a_full_queue_makes_the_caller_wait_rather_than_drop() -> None:
    inner = SlowWriter(delay_s=0.002)
    writer = QueuedWriter(inner, max_frames=4)
    for i in range(30):
        writer.write_frame(i)
    writer.close()
    assert inner.rows == list(range(30))


def test_a_writer_error_stops_writing_and_reaches_the_owner() -> None:
    inner = SlowWriter(fail_at=5)
    writer = QueuedWriter(inner)
    for i in range(10):
        writer.write_frame(i)
    with pytest.raises(OSError, match="disk full"):
        writer.close()
    assert inner.rows == [0, 1, 2, 3, 4] and inner.closed
    assert isinstance(writer.error, OSError)
    with pytest.raises(ValueError, match="after close"):
        writer.write_frame(11)
