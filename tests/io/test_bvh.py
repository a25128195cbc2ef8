"""BVH reader/writer and forward kinematics, checked against bvhio on the real CMU file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh import parse_bvh, read_bvh, write_bvh

bvhio = pytest.importorskip("bvhio")

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
"""


def test_cmu_round_trip_and_bvhio_agrees(shared_data: Path, tmp_path: Path) -> None:
    cmu = read_bvh(shared_data / "trajectories" / "cmu_131_01.bvh")
    assert len(cmu.joints) == 31 and cmu.motion.shape == (994, cmu.n_channels)
    write_bvh(cmu, tmp_path / "ours.bvh")
    back = read_bvh(tmp_path / "ours.bvh")
    assert back.names == cmu.names and back.frame_time == pytest.approx(cmu.frame_time)
    assert np.max(np.abs(back.motion - cmu.motion)) < 1e-6
    pos, _ = cmu.forward_kinematics()
    root = bvhio.readAsHierarchy(str(tmp_path / "ours.bvh"))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert set(cmu.names) <= set(joints)
    for frame in (0, 500, 993):  # mixed ZYX / ZXY orders: bvhio's FK is the reference
        root.loadPose(frame)
        for k, name in enumerate(cmu.names):
            np.testing.assert_allclose(joints[name].PositionWorld, pos[frame, k], atol=1e-3)


def test_hierarchy_only_and_end_sites(tmp_path: Path) -> None:
    bvh = parse_bvh(SMALL)
    assert bvh.names == ["Hips", "Knee"] and len(bvh.motion) == 0
    pos, _ = bvh.forward_kinematics()
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [0, -40, 0]])
    np.testing.assert_allclose(bvh.end_site_positions()["Knee"][0], [0, -80, 0])
    write_bvh(bvh, tmp_path / "h.bvh")
    assert read_bvh(tmp_path / "h.bvh").names == ["Hips", "Knee"]


def test_motion_rotation_order() -> None:
    text = SMALL + "MOTION\nFrames: 1\nFrame Time: 0.01\n1 2 3 90 0 0 0 0 0\n"
    bvh = parse_bvh(text)
    pos, _ = bvh.forward_kinematics()
    # Root at (1, 2, 3), rotated 90 degrees about Z: the knee offset (0, -40, 0) -> (40, 0, 0).
    np.testing.assert_allclose(pos[0, 1], [41, 2, 3], atol=1e-9)


def test_bad_files() -> None:
    with pytest.raises(InputError, match="HIERARCHY"):
        parse_bvh("ROOT x")
    with pytest.raises(InputError, match="channels"):
        parse_bvh(SMALL.replace("Xrotation Zrotation", "Wrotation Zrotation"))
    with pytest.raises(InputError, match="holds 0"):
        parse_bvh(SMALL + "MOTION\nFrames: 2\nFrame Time: 0.01\n")
