"""``process -o x.c3d`` and ``process --stream HOST:PORT``: the C3D and OSC outputs of
a real run."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, render_take
from openmocap_studio.cli import main
from openmocap_studio.io.c3d import read_c3d
from openmocap_studio.io.trc import read_trc


@pytest.fixture(scope="module")
def take(tmp_path_factory: pytest.TempPathFactory) -> SynthTakeResult:
    scene = PendulumScene(3)
    rig = SyntheticRig.around(scene, 3, seed=1)
    return render_take(scene, rig, tmp_path_factory.mktemp("pend") / "take", frames=12)


def _process(take: Path, out: Path, *extra: str) -> int:
    args = ["process", str(take), "--calibration", str(take / "calibration.json")]
    args += ["--labels", str(take / "labels.json"), "-o", str(out), "-q", *extra]
    return main(args)


def test_c3d_output_and_stream(take: SynthTakeResult, tmp_path: Path) -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    port = rx.getsockname()[1]
    out = tmp_path / "out.c3d"
    assert _process(take.take_dir, out, "--stream", f"127.0.0.1:{port}") == 0
    got = read_c3d(out)
    truth = read_trc(take.take_dir / "ground_truth.trc")
    assert got.n_frames == 12 and got.names == truth.names
    assert np.nanmax(np.abs(got.xyz - truth.xyz)) < 1.0  # mm
    frames = []
    for _ in range(12):
        bundle = OscBundle(rx.recv(65536))
        head = next(iter(bundle))
        frames.append(head.params[0])
        markers = {m.address.rsplit("/", 1)[1]: m.params for m in list(bundle)[1:]}
        i = len(frames) - 1
        for name, xyz in markers.items():
            np.testing.assert_allclose(xyz, got.xyz[i, got.names.index(name)], atol=1e-3)
    rx.close()
    assert frames == sorted(frames) and len(set(frames)) == 12


def test_bad_stream_address(take: SynthTakeResult, tmp_path: Path, capsys) -> None:
    assert _process(take.take_dir, tmp_path / "o.trc", "--stream", "nowhere") == 2
    assert "--stream" in capsys.readouterr().err
