"""Receive the studio's OSC stream and print one line per frame.

    python scripts/osc_receiver.py [--host 127.0.0.1] [--port 9000]
    openmocap-studio process TAKE ... -o out.trc --stream 127.0.0.1:9000

Address scheme: docs/streaming.md. The same handlers work in Blender (run the
server in a thread from a script), TouchDesigner (OSC In DAT) or Unity (any
OSC library): a /mocap/frame message starts a frame, /mocap/marker/<name>
messages follow in the same bundle.
"""

from __future__ import annotations

import argparse

from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_server import BlockingOSCUDPServer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=9000)
    args = parser.parse_args()
    markers: dict[str, tuple[float, float, float]] = {}
    frame: list[object] = []

    def on_frame(_address: str, index: int, time_s: float, count: int) -> None:
        if frame:  # the previous frame is complete
            print_frame()
        frame[:] = [index, time_s, count]
        markers.clear()

    def on_marker(address: str, x: float, y: float, z: float) -> None:
        markers[address.rsplit("/", 1)[-1]] = (x, y, z)

    def print_frame() -> None:
        index, time_s, count = frame
        first = next(iter(markers.items()), None)
        shown = f"{first[0]} = ({first[1][0]:.1f}, {first[1][1]:.1f}, {first[1][2]:.1f}) mm"
        print(f"frame {index} t={time_s:.3f}s {count} markers; {shown if first else ''}")

    dispatcher = Dispatcher()
    dispatcher.map("/mocap/frame", on_frame)
    dispatcher.map("/mocap/marker/*", on_marker)
    server = BlockingOSCUDPServer((args.host, args.port), dispatcher)
    print(f"listening on {args.host}:{args.port} (Ctrl+C to stop)")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()


if __name__ == "__main__":
    main()
