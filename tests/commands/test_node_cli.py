"""``openmocap-studio node`` and ``openmocap-studio keys`` (spec §6), on loopback.

A tiny fake hub (a ZeroMQ ROUTER on 127.0.0.1 answering pings with pongs whose
``start_at`` is the first ping's time + 0.2 s) receives what the node process
sends. No test asserts how long something took.
"""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

from openmocap_studio import cli
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.io import node_protocol as proto

FRAMES = 20
TIMEOUT_S = 60.0


class FakeHub:
    """Records ``(identity, Message)``; a CURVE server when given a keys folder."""

    def __init__(self, keys_dir: Path | None = None) -> None:
        self.ctx = zmq.Context()
        self.auth = None
        self.sock = self.ctx.socket(zmq.ROUTER)
        if keys_dir is not None:
            self.auth = ThreadAuthenticator(self.ctx)
            self.auth.start()
            self.auth.configure_curve(domain="*", location=str(keys_dir / "authorized"))
            public, secret = zmq.auth.load_certificate(str(keys_dir / "hub.key_secret"))
            self.sock.curve_publickey, self.sock.curve_secretkey = public, secret
            self.sock.curve_server = True
        port = self.sock.bind_to_random_port("tcp://127.0.0.1")
        self.address = f"tcp://127.0.0.1:{port}"
        self.start_at: float | None = None
        self.received: list[tuple[bytes, proto.Message]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="fake-hub")
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            if not self.sock.poll(10):
                continue
            identity, *frames = self.sock.recv_multipart()
            message = proto.decode(frames)
            self.received.append((identity, message))
            if message.kind == "ping":
                now = time.monotonic()
                if self.start_at is None:
                    self.start_at = now + 0.2
                pong = {"t0": message.header["t0"], "t_hub": now, "start_at": self.start_at}
                self.sock.send_multipart([identity, *proto.encode("pong", pong)])

    def of(self, camera_id: str, kind: str | None = None) -> list[proto.Message]:
        ids = {i for i, m in self.received if m.kind == "hello" and m.header["id"] == camera_id}
        return [m for i, m in list(self.received) if i in ids and kind in (None, m.kind)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close(linger=0)
        if self.auth is not None:
            self.auth.stop()
        self.ctx.term()


@pytest.fixture
def hub():
    made: list[FakeHub] = []

    def make(keys_dir: Path | None = None) -> FakeHub:
        made.append(FakeHub(keys_dir))
        return made[-1]

    yield make
    for h in made:
        h.close()


@pytest.fixture(scope="module")
def take(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = PendulumScene(3)
    rig = SyntheticRig.around(scene, 3, width=320, height=240, seed=4)
    out = tmp_path_factory.mktemp("node_cli") / "pendulum"
    render_take(scene, rig, out, frames=FRAMES, seed=4, workers=2)
    return out


def main(argv: list[str]) -> int:
    """``cli.main`` in this process; a usage error's SystemExit as its code."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def node_process(*args: str, sigint_ignored: bool = False) -> subprocess.Popen[str]:
    """``openmocap-studio node ARGS`` as a subprocess; ``sigint_ignored``: started
    as a shell script's background job is (SIGINT ignored)."""

    def ignore_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen(
        [sys.executable, "-m", "openmocap_studio.cli", "node", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ignore_sigint if sigint_ignored else None,
    )


def wait_for(predicate, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def test_a_node_replays_one_camera_of_a_take_and_exits_0(take: Path, hub) -> None:
    h = hub()
    r = subprocess.run(
        [sys.executable, "-m", "openmocap_studio.cli", "node", "--hub", h.address,
         "--take", str(take), "--id", "cam1"],
        capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    got = h.of("cam1")
    assert [m.header["index"] for m in got if m.kind == "pois"] == list(range(FRAMES))
    assert got[-1].kind == "end"
    assert got[0].header["source"].startswith("take ")
    # Results on stdout (one summary line), progress on stderr.
    assert r.stdout.splitlines() == [r.stdout.strip()]
    assert r.stdout.startswith(f"{FRAMES} frames sent, 0 dropped, ")
    assert "node cam1:" in r.stderr and h.address in r.stderr


def test_keys_writes_the_files_and_a_keyed_node_reaches_a_curve_hub(
    take: Path, tmp_path: Path, hub, capsys
) -> None:
    keys = tmp_path / "keys"
    assert cli.main(["keys", str(keys)]) == 0
    out, err = capsys.readouterr()
    names = ["hub.key", "hub.key_secret", "node.key", "node.key_secret", "authorized/node.key"]
    assert out.splitlines() == [str(keys / n) for n in names]
    assert "scp" in err and "hub.key_secret" in err
    for n in names:
        assert (keys / n).is_file()
    for secret in ("hub.key_secret", "node.key_secret"):
        assert stat.S_IMODE((keys / secret).stat().st_mode) == 0o600
        assert zmq.auth.load_certificate(str(keys / secret))[1]
    assert zmq.auth.load_certificate(str(keys / "hub.key"))[1] is None
    assert (keys / "authorized/node.key").read_bytes() == (keys / "node.key").read_bytes()
    # Keys already there: kept unless --force.
    before = (keys / "hub.key_secret").read_bytes()
    assert cli.main(["keys", str(keys)]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and "--force" in err
    assert (keys / "hub.key_secret").read_bytes() == before
    assert cli.main(["keys", str(keys), "--force"]) == 0
    capsys.readouterr()
    assert (keys / "hub.key_secret").read_bytes() != before

    h = hub(keys)
    plain = node_process("--hub", h.address, "--take", str(take), "--id", "cam2")
    keyed = node_process("--hub", h.address, "--take", str(take), "--id", "cam0",
                         "--keys", str(keys))  # fmt: skip
    try:
        _, err = keyed.communicate(timeout=TIMEOUT_S)
        assert keyed.returncode == 0, err
        assert [m.header["index"] for m in h.of("cam0", "pois")] == list(range(FRAMES))
        # The node without the keys never got through; it waits until Ctrl+C.
        assert not h.of("cam2") and {i for i, _ in h.received} == {h.received[0][0]}
        assert plain.poll() is None
        plain.send_signal(signal.SIGINT)
        out, err = plain.communicate(timeout=TIMEOUT_S)
        assert plain.returncode == 130, err
        assert out == "" and err.splitlines()[-1] == "openmocap-studio node: interrupted"
    finally:
        for p in (plain, keyed):
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.mark.parametrize("sigint_ignored", [False, True], ids=["foreground", "background-job"])
def test_ctrl_c_stops_a_synthetic_node_cleanly(hub, sigint_ignored) -> None:
    h = hub()
    p = node_process("--hub", h.address, "--camera", "synthetic", "--id", "cam1",
                     "--cameras", "2", "--fps", "30", "--threshold", "200",
                     sigint_ignored=sigint_ignored)  # fmt: skip
    try:
        wait_for(lambda: len(h.of("cam1", "pois")) >= 3 or p.poll() is not None, "frames")
        assert p.poll() is None, p.communicate()[1]
        hello = h.of("cam1", "hello")[0].header
        assert (hello["width"], hello["height"], hello["fps"]) == (640, 480, 30.0)
        assert hello["frame_count"] is None and hello["detector"]["threshold"] == 200
        assert all(m.header["n"] > 0 for m in h.of("cam1", "pois"))
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=TIMEOUT_S)
        assert p.returncode == 130, err
        assert out == "" and "interrupted" in err and "frames sent" in err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--hub", "127.0.0.1:5600", "--camera", "synthetic"], "--hub"),
        (["--hub", "tcp://127.0.0.1:99999", "--camera", "synthetic"], "--hub"),
        (["--hub", "tcp://*:5600", "--camera", "synthetic"], "--hub"),
        (["--hub", "tcp://127.0.0.1:5600"], "--camera"),
        (["--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic", "--take", "x"], "--take"),
        (["--hub", "tcp://127.0.0.1:5600", "--camera", "bogus"], "--camera"),
        (["--hub", "tcp://127.0.0.1:5600", "--camera", "/dev/video97"], "--camera"),
        (
            [
                "--hub",
                "tcp://127.0.0.1:5600",
                "--camera",
                "synthetic",
                "--id",
                "cam7",
                "--cameras",
                "2",
            ],
            "--id",
        ),
        (
            ["--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic", "--cameras", "0"],
            "--cameras",
        ),
        (["--hub", "tcp://127.0.0.1:5600", "--camera", "0", "--cameras", "2"], "--cameras"),
        (
            ["--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic", "--threshold", "300"],
            "--threshold",
        ),
        (
            ["--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic", "--keys", "no/such"],
            "no/such",
        ),
        (["--hub", "tcp://127.0.0.1:5600", "--take", "TAKE"], "--id"),
        (["--hub", "tcp://127.0.0.1:5600", "--take", "TAKE", "--id", "cam9"], "--id"),
        (
            ["--hub", "tcp://127.0.0.1:5600", "--take", "TAKE", "--id", "cam0", "--cameras", "3"],
            "--cameras",
        ),
        (
            ["--hub", "tcp://127.0.0.1:5600", "--take", "no/such/take", "--id", "cam0"],
            "no/such/take",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_the_option(
    args: list[str], named: str, take: Path, tmp_path: Path, capsys
) -> None:
    args = [str(take) if a == "TAKE" else a for a in args]
    assert main(["node", *args]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and named in err, err


def test_keys_with_a_missing_file_exit_2(tmp_path: Path, capsys) -> None:
    keys = tmp_path / "keys"
    assert cli.main(["keys", str(keys)]) == 0
    (keys / "hub.key").unlink()
    capsys.readouterr()
    assert cli.main(["node", "--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic",
                     "--keys", str(keys)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "hub.key" in err and "openmocap-studio keys" in err
    (keys / "node.key_secret").write_text("public-key = 'short'\n")
    assert cli.main(["node", "--hub", "tcp://127.0.0.1:5600", "--camera", "synthetic",
                     "--keys", str(keys)]) == 2  # fmt: skip
    assert "node.key_secret" in capsys.readouterr().err


def test_no_pyside_in_a_node_process() -> None:
    """A node runs on a small board: no Qt imported (headless code)."""
    code = (
        "import sys, openmocap_studio.commands.node as n, openmocap_studio.runtime.node as r; "
        "print('PySide6' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env={**os.environ}, timeout=TIMEOUT_S)  # fmt: skip
    assert r.stdout.strip() == "False"
