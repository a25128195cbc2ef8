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
    first = next(i for i, share in enumerate(placed) if share >= 0.95)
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


def test_after_a_stall_in_every_camera_the_names_are_back_within_5_frame_sets(
    core: MocapCore, tmp_path, wait_until
) -> None:
    """Every camera stops for 20 frames (a driver's read timeout each: USB, a busy
    hub); free-running at 100 Hz with the walker's marker set and no clicks (as
    scripts/bench_live_labelling.py), the names are back within 5 frame sets of
    the first one after it, and never wrong."""
    from openmocap_studio.cameras.fault_injection import Fault, FaultInjectingCamera
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import WalkingScene
    from openmocap_studio.io.markerset_file import write_marker_set
    from openmocap_studio.pipeline.labelling.learn import learn_marker_set

    fps, stall_at, stall = 100.0, 300, 20
    scene = WalkingScene(rate_hz=fps)
    rig = SyntheticRig.around(scene, 4)
    inner = rig.cameras(realtime=False, fps=fps, loop=True)
    cams = [FaultInjectingCamera(c, [Fault("stop", at=stall_at, frames=stall)]) for c in inner]
    path = tmp_path / "walker.json"
    write_marker_set(learn_marker_set(scene.trajectories(300)), path)
    core.use_cameras(cams, rig.calibration)
    core.load_marker_set(path)
    core.start()
    wait_until(lambda: (fs := core.latest_frame_set()) is not None and fs.index >= 360, 60)
    history = core.stage_history(60.0)
    core.stop()
    placed: dict[int, float] = {}
    for snap in history:
        rec = snap.reconstruction
        order = [rec.names.index(n) for n in scene.names]
        err = np.linalg.norm(rec.xyz[order] - scene.positions(snap.index), axis=1)
        ok = np.isfinite(err)
        assert np.all(err[ok] < 30.0), (snap.index, err)  # never a wrong name
        placed[snap.index] = ok.mean()
    after = sorted(i for i in placed if i >= stall_at + stall)
    assert after, "no frame set after the stall"
    assert after[0] <= stall_at + stall + 5  # the cameras are back at once
    back = next(k for k, i in enumerate(after) if placed[i] >= 0.95)
    assert back <= 5, [(i, round(placed[i], 2)) for i in after[:10]]
