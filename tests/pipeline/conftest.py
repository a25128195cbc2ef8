"""Synthetic takes with ground truth, rendered once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, render_take

WALK_TRC = Path(__file__).resolve().parents[1] / "data" / "opensim_gait2354_subject01_walk1.trc"


def render_walk(out: Path, n_cameras: int, frames: int | None = None) -> SynthTakeResult:
    """The real walking trajectory (41 markers, 60 Hz) through a rig of ``n_cameras``
    640x480 cameras (f 600 px, k1 -0.1), sensor noise σ 2."""
    scene = TrajectoryScene.from_file(WALK_TRC)
    rig = SyntheticRig.around(scene, n_cameras, seed=0)
    return render_take(scene, rig, out, frames=frames, noise_sigma=2.0, seed=0)


@pytest.fixture(scope="session")
def walk4_take(tmp_path_factory: pytest.TempPathFactory) -> SynthTakeResult:
    return render_walk(tmp_path_factory.mktemp("walk4") / "take", 4)


@pytest.fixture(scope="session")
def walk4_short(tmp_path_factory: pytest.TempPathFactory) -> SynthTakeResult:
    return render_walk(tmp_path_factory.mktemp("walk4s") / "take", 4, frames=20)
