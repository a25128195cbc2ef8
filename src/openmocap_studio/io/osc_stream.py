"""Live stream of reconstructed frames over OSC (python-osc), one UDP bundle per frame.

Address scheme (docs/streaming.md)::

    /mocap/frame         int32 frame index, float32 time (s), int32 markers in this bundle
    /mocap/marker/<name> float32 x, y, z (mm, world: Z up)   one per reconstructed marker
    /mocap/rigid/<body>  float32 x, y, z (mm), float32 qw, qx, qy, qz, int32 markers,
                         float32 residual_mm                  one per rigid body found

``<name>`` is the marker label with the characters OSC forbids in an address
(space ``# * , / ? [ ] { }``) replaced by ``_``, ``<body>`` the rigid body's
name likewise. A marker not reconstructed in a frame, or a rigid body not found,
is not sent in that bundle. The rigid bodies come after the markers, when poses
are given to ``write_frame(rec, poses)`` (the solver's ``BodyPose``: position of
the body frame's origin, quaternion ``(w, x, y, z)`` body → world, the markers
fitted and their RMS residual; file-formats.md §8). The bundle's time tag is
"immediately".

:class:`OscStreamWriter` has the output-writer shape (``open`` / ``write_frame`` /
``close``), so the runtime and ``process --stream`` feed it like a file writer;
``open``'s ``path`` is ``HOST:PORT`` (or ``PORT``; host 127.0.0.1 by default).
"""

from __future__ import annotations

import re
import socket
from collections.abc import Sequence
from os import PathLike

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from openmocap_studio.errors import InputError
from openmocap_studio.io.output_writer import AbstractOutputWriter
from openmocap_studio.io.poses_file import PoseLike
from openmocap_studio.model.reconstruction import Reconstruction

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9000
PREFIX = "/mocap"
_FORBIDDEN = re.compile(r"[\s#*,/?\[\]{}]")


def osc_name(name: str) -> str:
    """The address part for a marker label (forbidden characters → ``_``)."""
    return _FORBIDDEN.sub("_", name) or "_"


def parse_address(text: str, source: str = "--stream") -> tuple[str, int]:
    """``"HOST:PORT"``, ``":PORT"`` or ``"PORT"`` → (host, port); InputError otherwise."""
    text = str(text).strip()
    host, _, port_text = text.rpartition(":")
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise InputError(f"{text!r} is not HOST:PORT (e.g. 127.0.0.1:9000)", source) from None
    if not 0 < port < 65536:
        raise InputError(f"port {port} is outside 1-65535", source)
    return host, port


class OscStreamWriter(AbstractOutputWriter):
    """Sends every frame written as one OSC bundle over UDP (scheme in the module
    docstring). UDP never blocks the capture: a receiver that is not there loses
    the frames, it does not slow us. An output writer whose "path" is HOST:PORT
    (not registered by extension: it is chosen with ``--stream``)."""

    name = "osc"
    extension = ""
    #: ``write_frame(rec, poses)`` sends the rigid bodies too (the live capture asks).
    takes_poses = True

    def __init__(self) -> None:
        self.host = DEFAULT_HOST
        self.port = DEFAULT_PORT
        self.names: tuple[str, ...] = ()
        self.frames_sent = 0
        self.bytes_sent = 0
        self._sock: socket.socket | None = None
        self._target: tuple[str, int] | None = None
        self._addresses: dict[str, str] = {}
        self._rigid_addresses: dict[str, str] = {}

    def open(
        self,
        path: str | PathLike[str],
        names: Sequence[str] = (),
        rate_hz: float = 0.0,
        units: str = "mm",
    ) -> None:
        """Start streaming to ``path`` = ``HOST:PORT``. ``names`` are optional (any
        marker of a frame is sent); InputError for a bad address or unknown host."""
        if self._sock is not None:
            raise ValueError("OscStreamWriter is already open")
        self.host, self.port = parse_address(str(path))
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise InputError(f"unknown host {self.host!r} ({exc.strerror})", "--stream") from None
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._target = info[4][:2]
        self.names = tuple(names)

    def bundle(
        self, reconstruction: Reconstruction, poses: Sequence[PoseLike | None] = ()
    ) -> bytes:
        """The OSC bundle (bytes) for one frame: its markers, then the rigid bodies
        of ``poses`` that were found (None and poses with NaN are left out)."""
        builder = OscBundleBuilder(IMMEDIATELY)
        xyz = reconstruction.xyz
        ok = np.all(np.isfinite(xyz), axis=1)
        head = OscMessageBuilder(address=f"{PREFIX}/frame")
        head.add_arg(int(reconstruction.index), "i")
        head.add_arg(float(reconstruction.time_s), "f")
        head.add_arg(int(ok.sum()), "i")
        builder.add_content(head.build())
        for name, point, present in zip(reconstruction.names, xyz, ok, strict=True):
            if not present:
                continue
            address = self._addresses.get(name)
            if address is None:
                address = self._addresses[name] = f"{PREFIX}/marker/{osc_name(name)}"
            msg = OscMessageBuilder(address=address)
            for value in point:
                msg.add_arg(float(value), "f")
            builder.add_content(msg.build())
        for pose in poses:
            if pose is None:
                continue
            values = [*np.asarray(pose.position_mm).tolist(), *np.asarray(pose.quaternion).tolist()]
            if len(values) != 7 or not all(np.isfinite(values)):
                continue
            address = self._rigid_addresses.get(pose.body)
            if address is None:
                address = self._rigid_addresses[pose.body] = f"{PREFIX}/rigid/{osc_name(pose.body)}"
            msg = OscMessageBuilder(address=address)
            for value in values:
                msg.add_arg(float(value), "f")
            msg.add_arg(int(pose.markers), "i")
            msg.add_arg(float(pose.residual_mm), "f")
            builder.add_content(msg.build())
        return builder.build().dgram

    def write_frame(
        self, reconstruction: Reconstruction, poses: Sequence[PoseLike | None] = ()
    ) -> None:
        """Send the frame, with the rigid bodies of ``poses`` (one per body or
        None: what ``RigidBodySolver.solve`` returns for the frame; default none).
        Dropped, not queued, when the OS buffer is full."""
        if self._sock is None:
            raise ValueError("OscStreamWriter is not open")
        data = self.bundle(reconstruction, poses)
        try:
            self._sock.sendto(data, self._target)  # type: ignore[arg-type]
        except (BlockingIOError, ConnectionRefusedError):
            return  # nobody listening or buffer full: live data is not worth a stall
        self.frames_sent += 1
        self.bytes_sent += len(data)

    def close(self) -> None:
        """Stop (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "OscStreamWriter", "osc_name", "parse_address"]
