"""OSC stream benchmark: frames/s sustained and send→receive latency on loopback.

    python scripts/bench_stream.py [--markers 50] [--frames 5000] [--rate HZ]

Flat out (the default) measures throughput; the latency then includes the
receiver's queue (it decodes in a thread of the same process). ``--rate 120``
paces frames as a capture would and measures the latency of one frame.

A receiver thread decodes every bundle (python-osc) and records the arrival time;
latency is arrival minus the time write_frame was called for that frame.
"""

from __future__ import annotations

import argparse
import socket
import threading
import time

import numpy as np
from pythonosc.osc_bundle import OscBundle

from openmocap_studio.io.osc_stream import OscStreamWriter
from openmocap_studio.model.reconstruction import Reconstruction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--markers", type=int, default=50)
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--rate", type=float, default=0.0, help="pace frames at HZ (0: flat out)")
    args = parser.parse_args()
    names = tuple(f"M{i:02d}" for i in range(args.markers))
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(1.0)
    arrivals: dict[int, float] = {}

    def receive() -> None:
        while len(arrivals) < args.frames:
            try:
                data = rx.recv(65536)
            except TimeoutError:
                return
            head = next(iter(OscBundle(data)))
            arrivals[head.params[0]] = time.perf_counter()

    thread = threading.Thread(target=receive)
    thread.start()
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-2000, 2000, (args.frames, args.markers, 3))
    sent = np.zeros(args.frames)
    residual = np.zeros(args.markers)
    stream = OscStreamWriter()
    stream.open(f"127.0.0.1:{rx.getsockname()[1]}", names)
    start = time.perf_counter()
    for i in range(args.frames):
        if args.rate > 0:
            while time.perf_counter() < start + i / args.rate:
                time.sleep(0.0002)
        sent[i] = time.perf_counter()
        stream.write_frame(Reconstruction(i, i / 100.0, names, xyz[i], residual))
    elapsed = time.perf_counter() - start
    thread.join()
    stream.close()
    rx.close()
    got = np.array(sorted(arrivals))
    latency = np.array([arrivals[i] - sent[i] for i in got]) * 1e3
    print(
        f"{args.markers} markers, {args.frames} frames: {args.frames / elapsed:.0f} frames/s sent, "
        f"{len(got)} received ({100 * len(got) / args.frames:.1f} %), "
        f"{stream.bytes_sent / max(stream.frames_sent, 1):.0f} bytes/bundle"
    )
    if len(latency):
        print(
            f"latency ms: median {np.median(latency):.3f}, p99 {np.percentile(latency, 99):.3f}, "
            f"max {latency.max():.3f}"
        )


if __name__ == "__main__":
    main()
