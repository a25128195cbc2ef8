"""The demo rig names its markers itself: no clicks, no labels file (issue 11)."""

from __future__ import annotations

import numpy as np

from openmocap_studio.runtime.core import MocapCore


def test_the_demo_rig_labels_itself_within_10_frames_of_play(core: MocapCore, wait_until) -> None:
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False)
    assert core.marker_set is not None and core.current_labels().cameras == {}
    core.start()
    wait_until(lambda: (fs := core.latest_frame_set()) is not None and fs.index >= 60, 60)
    history = core.stage_history(60.0)
    core.stop()
    truth_scene = core.camera(core.camera_ids[0]).scene
    placed = []
    for snap in history:
        rec = snap.reconstruction
        truth = truth_scene.positions(snap.index)
        order = [rec.names.index(n) for n in truth_scene.names]
        err = np.linalg.norm(rec.xyz[order] - truth, axis=1)
        ok = np.isfinite(err)
        assert np.all(err[ok] < 30.0), (snap.index, err)  # never a wrong name
        placed.append(ok.mean())
    first = next(i for i, share in enumerate(placed) if share >= 0.9)
    assert history[first].index <= 10
    assert np.mean(placed[first:]) >= 0.95


TORSO = ("Hips", "Chest", "Head", "LeftUpLeg", "RightUpLeg")  # rigid in the walking scene


def test_a_rigid_body_made_while_capturing_is_posed_from_the_next_frame_sets(
    lockstep_rig: MocapCore, wait_until
) -> None:
    core = lockstep_rig
    core.start()
    wait_until(lambda: (fs := core.latest_frame_set()) is not None and fs.index >= 20, 60)
    core.create_rigid_body("torso", TORSO)
    made_at = core.latest_frame_set().index
    wait_until(lambda: core.latest_frame_set().index >= made_at + 30, 60)
    history = [s for s in core.stage_history(60.0) if s.index > made_at + 5]
    core.stop()
    assert history
    scene = core.camera(core.camera_ids[0]).scene
    order = [scene.names.index(n) for n in TORSO]
    errors = []
    for snap in history:
        poses = {p.body: p for p in snap.poses}
        assert "torso" in poses, snap.index  # no restart needed
        truth = scene.positions(snap.index)[order].mean(axis=0)  # the body frame's origin
        errors.append(np.linalg.norm(np.asarray(poses["torso"].position_mm) - truth))
    assert max(errors) < 1.0, max(errors)
    assert core.marker_set is not None and any(s.rigid for s in core.marker_set.segments)
