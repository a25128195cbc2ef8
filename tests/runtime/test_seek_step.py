"""Seek, then step, on a replayed take: every step is taken, from the frame sought.

``MocapCore.seek`` returns once the frame is shown (position and every camera's
snapshot), so a step asked right after it counts from the frame sought. Before,
the seek returned when the capture thread had only noted it: the position still
said the frame before the seek until the frame set was done (the cameras' panes
could show the new frame already), and a step counted from that position
advanced "from the wrong frame" - the GUI test's step helper saw it as a step not
taken, under load.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.runtime.core import MocapCore

FRAMES = 20
ROUNDS = 60
STEPS = 3


@pytest.fixture(scope="module")
def small_take(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = WalkingScene(rate_hz=100.0)
    rig = SyntheticRig.around(scene, 2, width=320, height=240, seed=1)
    out = tmp_path_factory.mktemp("take") / "walk"
    render_take(scene, rig, out, frames=FRAMES, seed=1, workers=2)
    return out


def _shown(core: MocapCore) -> int | None:
    """The frame every pane shows and the position says, or None while they differ."""
    snaps = [core.latest_camera(c) for c in core.camera_ids]
    indices = {s.index if s is not None else None for s in snaps}
    position = core.position
    return position if indices == {position} else None


@pytest.mark.parametrize("realtime", [True, False], ids=["paced", "fast"])
def test_every_step_after_a_seek_is_taken(small_take, core, wait_until, realtime) -> None:
    core.open_take(small_take, realtime=realtime)  # the studio opens takes paced
    core.start()  # paused on frame 0
    wait_until(lambda: core.latest_frame_set() is not None, timeout=60, what="frame 0")
    rng = random.Random(7)
    for round_ in range(ROUNDS):
        # Frame 0 (the labels' frame: tracking restarts), the frame shown, any other.
        k = (0, core.position, rng.randrange(FRAMES - STEPS))[round_ % 3]
        k = min(k, FRAMES - 1 - STEPS)
        core.seek(k)
        assert (core.position, _shown(core)) == (k, k), f"round {round_}: seek({k}) not shown"
        for step in range(STEPS):
            before = core.position
            core.step()
            wait_until(lambda b=before: core.position > b, what=f"round {round_} step {step}")
            assert core.position == before + 1, f"round {round_}: step from {before}"
            wait_until(lambda b=before: _shown(core) == b + 1, what="every camera on the step")
        assert core.position == k + STEPS and not core.is_playing
