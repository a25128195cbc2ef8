"""``openmocap-studio --headless --hub ADDR`` fed by ``openmocap-studio node --take``
processes (spec §6, issue 12): the hub writes the take's frame numbers, exits 0 when
every node has sent its last frame, and its TRC is what ``process`` writes. Loopback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.io.trc import read_trc

CLI = [sys.executable, "-m", "openmocap_studio.cli"]


def free_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.slow
def test_nodes_replaying_a_take_give_the_hub_the_trc_process_writes(tmp_path: Path) -> None:
    scene = PendulumScene(3, rate_hz=50.0)
    rig = SyntheticRig.around(scene, 3, seed=1)
    take = render_take(scene, rig, tmp_path / "take", frames=60).take_dir
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "QT_QPA_PLATFORM")}
    cal, labels = str(take / "calibration.json"), str(take / "labels.json")
    ref = tmp_path / "process.trc"
    subprocess.run([*CLI, "process", str(take), "--calibration", cal, "--labels", labels,
                    "-o", str(ref), "-q"], check=True, env=env, timeout=120)  # fmt: skip
    address = free_address()
    out = tmp_path / "hub.trc"
    hub = subprocess.Popen(
        [*CLI, "--headless", "--hub", address, "--calibration", cal, "--labels", labels,
         "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    nodes = [
        subprocess.Popen([*CLI, "node", "--hub", address, "--take", str(take), "--id", cam, "-q"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        for cam in ("cam0", "cam1", "cam2")
    ]  # fmt: skip
    try:
        stdout, stderr = hub.communicate(timeout=120)
    finally:
        for node in nodes:
            node.wait(timeout=30)
    assert hub.returncode == 0, stderr
    assert all(node.returncode == 0 for node in nodes), [n.stderr.read() for n in nodes]
    lines = stdout.splitlines()
    assert lines[0] == str(out)
    frames, dropped = lines[-1].split(" frames, ")[0], lines[-1].split(", ")[1]
    assert (frames, dropped) == ("60", "0 dropped"), lines
    a, b = read_trc(ref), read_trc(out)
    assert (b.first_frame, len(b.xyz), b.names) == (a.first_frame, len(a.xyz), a.names)
    assert np.array_equal(np.isnan(a.xyz), np.isnan(b.xyz))
    np.testing.assert_allclose(b.xyz, a.xyz, atol=1e-9, equal_nan=True)


def test_hub_options_are_checked(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "QT_QPA_PLATFORM")}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([*CLI, *args], capture_output=True, text=True, env=env, timeout=60)

    r = run("--headless", "--hub", "tcp://127.0.0.1:5999", "-o", str(tmp_path / "x.trc"))
    assert r.returncode == 2 and "--calibration" in r.stderr
    r = run("--headless", "--hub", "localhost:5999", "--calibration", "nope.json",
            "-o", str(tmp_path / "x.trc"))  # fmt: skip
    assert r.returncode == 2 and "nope.json" in r.stderr
    r = run("--headless", "--hub", "tcp://127.0.0.1:5999", "--synthetic", "-o", "x.trc")
    assert r.returncode == 2 and "exactly one" in r.stderr
