"""Skeleton solve: markers on the joints of a moving CMU BVH solve back into that skeleton."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh import BvhFile, parse_bvh, read_bvh, write_bvh
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.skeleton_solve import solve_skeleton

MM_PER_UNIT = 56.444  # CMU BVH units to mm (1 unit = 1/0.45 inch)
FRAMES = 300


def _capture(shared_data: Path) -> tuple[BvhFile, np.ndarray]:
    """The CMU skeleton (rest pose only) and its joints' FK positions ``(F, J, 3)`` mm."""
    cmu = read_bvh(shared_data / "trajectories" / "cmu_131_01.bvh")
    cmu.motion = cmu.motion[:FRAMES]
    pos, _ = cmu.forward_kinematics()
    skeleton = copy.deepcopy(cmu)
    skeleton.motion = np.zeros((0, cmu.n_channels))
    return skeleton, pos * MM_PER_UNIT


def test_cmu_capture_solves_within_5mm_and_bvhio_reads_it(
    shared_data: Path, tmp_path: Path
) -> None:
    bvhio = pytest.importorskip("bvhio")
    skeleton, joints_mm = _capture(shared_data)
    traj = MarkerTrajectories(skeleton.names, joints_mm, 120.0)
    result = solve_skeleton(traj, skeleton)
    assert result.scale == pytest.approx(MM_PER_UNIT, rel=1e-6)
    write_bvh(result.bvh, tmp_path / "solved.bvh")
    back = read_bvh(tmp_path / "solved.bvh")
    pos, _ = back.forward_kinematics()
    rms = float(np.sqrt(np.mean(np.sum((pos - joints_mm) ** 2, axis=2))))
    print(f"CMU 131_01, {FRAMES} frames: FK RMS {rms:.2e} mm (solve says {result.rms_mm:.2e})")
    assert rms < 5.0 and result.rms_mm < 5.0
    assert back.frame_time == pytest.approx(1 / 120.0)
    root = bvhio.readAsHierarchy(str(tmp_path / "solved.bvh"))
    found = {j.Name: j for j, _, _ in root.layout()}
    for frame in (0, FRAMES // 2, FRAMES - 1):
        root.loadPose(frame)
        for k, name in enumerate(back.names):
            np.testing.assert_allclose(found[name].PositionWorld, joints_mm[frame, k], atol=0.05)


def test_scaled_skeleton_mapping_and_missing_markers(shared_data: Path) -> None:
    skeleton, joints_mm = _capture(shared_data)
    # The skeleton given at another size; the markers have other names and gaps.
    for joint in skeleton.joints:
        joint.offset = joint.offset * 0.37
    mapping = {name: f"M{k:02d}" for k, name in enumerate(skeleton.names)}
    xyz = joints_mm.copy()
    rng = np.random.default_rng(3)
    gone = rng.random(xyz.shape[:2]) < 0.02
    gone[:, 0] = False
    xyz[gone] = np.nan
    traj = MarkerTrajectories(list(mapping.values()), xyz, 120.0)
    result = solve_skeleton(traj, skeleton, mapping)
    assert result.scale == pytest.approx(MM_PER_UNIT / 0.37, rel=1e-6)
    pos, _ = result.bvh.forward_kinematics()
    err = np.linalg.norm(pos - joints_mm, axis=2)
    present = ~gone
    # 2 % of the samples gone: measured 0.51 mm RMS where present, 0.79 mm over all.
    assert np.sqrt(np.mean(err[present] ** 2)) < 2.0
    assert result.held.any()
    assert np.sqrt(np.mean(err**2)) < 5.0


SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 2 Xrotation Zrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
"""


def test_bad_inputs() -> None:
    skeleton = parse_bvh(SMALL)
    traj = MarkerTrajectories(["Hips", "Knee"], np.zeros((2, 2, 3)), 100.0)
    with pytest.raises(InputError, match="rotation channels"):
        solve_skeleton(traj, skeleton)
    skeleton = parse_bvh(SMALL.replace("CHANNELS 2 Xrotation Zrotation", "CHANNELS 0"))
    with pytest.raises(InputError, match="root"):
        solve_skeleton(MarkerTrajectories(["Knee"], np.zeros((2, 1, 3)), 100.0), skeleton)
    with pytest.raises(InputError, match="not in the skeleton"):
        solve_skeleton(traj, skeleton, {"Elbow": "Knee"})
    with pytest.raises(InputError, match="not in the trajectories"):
        solve_skeleton(traj, skeleton, {"Knee": "KNEE"})
