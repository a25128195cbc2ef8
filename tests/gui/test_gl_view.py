"""3D view: markers read back from the framebuffer, bones from the skeleton, frustums."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from openmocap_studio.cameras.synth_take import initial_labels
from openmocap_studio.gui.gl_view import VisualizationView, frustum_segments
from openmocap_studio.model.reconstruction import Reconstruction

pytestmark = [pytest.mark.gui, pytest.mark.gl]


def test_frustums_start_at_camera_centres(fake_core):
    cal = fake_core.calibration
    seg = frustum_segments(cal, 300.0)
    per_cam = len(seg) // len(cal)
    assert per_cam == 20
    for k, cam in enumerate(cal.cameras):
        s = seg[k * per_cam : (k + 1) * per_cam]
        np.testing.assert_allclose(s[0], -cam.R.T @ cam.t, atol=1e-9)
        far = s[1]
        # Cut at 300 mm along the optical axis and projecting on the image corner.
        assert (far - cam.center) @ cam.R[2] == pytest.approx(300.0)
        np.testing.assert_allclose(cam.project(far[None])[0], [-0.5, -0.5], atol=1e-6)


@pytest.fixture
def gl_view(qtbot, gl_available, fake_core):
    view = VisualizationView(core=fake_core)
    qtbot.addWidget(view)
    view.resize(640, 480)
    view.show()
    qtbot.waitExposed(view)
    return view


def _inject(core, xyz: np.ndarray) -> None:
    """Put a frame set with these markers (M, 3) mm into the fake core."""
    last = core.latest_frame_set()
    names = tuple(f"m{k}" for k in range(len(xyz)))
    rec = Reconstruction(last.index + 1, last.time_s, names, xyz, np.zeros(len(xyz)))
    core._latest_set = dataclasses.replace(last, index=last.index + 1, reconstruction=rec)


def test_framebuffer_shows_each_marker(qtbot, gl_view, fake_core):
    xs, ys = np.meshgrid([-900.0, 0.0, 900.0], [-600.0, 600.0])
    xyz = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 1000.0)], 1)
    xyz = np.vstack([xyz, [[np.nan, np.nan, np.nan]]])  # not reconstructed: not drawn
    _inject(fake_core, xyz)
    assert gl_view.refresh()
    assert gl_view.drawn_point_count() == 6
    assert gl_view.marker_blobs_on_screen() == 6
    _inject(fake_core, xyz[:2])
    gl_view.refresh()
    assert gl_view.drawn_point_count() == 2
    assert gl_view.marker_blobs_on_screen() == 2


def test_walking_rig_markers_and_bones(qtbot, gl_view, fake_core):
    from openmocap_studio.runtime.semantics import default_skeleton_path

    fake_core.load_skeleton(default_skeleton_path())
    labels = initial_labels(fake_core.rig.cameras(loop=True), fake_core.position)
    for cid, clicks in labels.cameras.items():
        for c in clicks:
            fake_core.set_label(cid, c.name, c.x, c.y)
    fake_core.step(2)
    gl_view.refresh()
    rec = fake_core.latest_frame_set().reconstruction
    assert gl_view.drawn_point_count() == int(rec.valid.sum()) >= 12
    assert gl_view.drawn_bone_count() >= 8
    assert gl_view.marker_blobs_on_screen() >= 1
