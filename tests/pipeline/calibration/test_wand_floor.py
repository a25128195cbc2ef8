"""The wand + floor flow (pipeline/calibration/wand_floor.py), shared by the CLI
(``take_samples.calibrate_wand_take``) and the calibration dialog."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from calib_synth import synthetic_lframe_views, synthetic_wand_rig

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.calibration.base import CALIBRATORS, CalibrationResult
from openmocap_studio.pipeline.calibration.ground_plane import align_to_lframe
from openmocap_studio.pipeline.calibration.params import WandFloorParams
from openmocap_studio.pipeline.calibration.take_samples import calibrate_wand_take
from openmocap_studio.pipeline.calibration.wand_floor import calibrate_wand_floor


@pytest.fixture(scope="module")
def solved():
    """A 4-camera rig, its wand samples, L-frame views and the flow run on them."""
    rig, samples, rng = synthetic_wand_rig(4, 800, 0.1)
    views = synthetic_lframe_views(rig, rng, 0.1)
    return rig, samples, views, calibrate_wand_floor(samples, views)


class _Given:
    """A stand-in wand calibrator that returns a known result (records its options)."""

    def __init__(self, result: CalibrationResult, seen: dict) -> None:
        self.result, self.seen = result, seen

    def calibrate(self, observations, progress=None) -> CalibrationResult:
        self.seen["observations"] = observations
        return self.result


@pytest.fixture
def given_result(monkeypatch: pytest.MonkeyPatch, solved) -> dict:
    """The flow's calibrator replaced by one returning ``solved``'s result at once."""
    seen: dict = {}

    def create(name: str, **options):
        seen["name"], seen["options"] = name, options
        return _Given(solved[3].result, seen)

    monkeypatch.setattr(CALIBRATORS, "create", create)
    return seen


def test_the_flow_calibrates_then_sets_the_floor(solved) -> None:
    rig, _, views, done = solved
    by_hand, misfit = align_to_lframe(done.result.calibration, views)
    assert done.lframe_misfit_mm == pytest.approx(misfit) and misfit < 2.0
    for est, hand, true in zip(done.calibration.cameras, by_hand.cameras, rig.models, strict=True):
        assert np.allclose(est.center, hand.center)
        assert np.linalg.norm(est.center - true.center) <= 5.0  # the true (floor) frame
    assert done.result.quality.rms_px <= 0.3


def test_without_the_lframe_the_world_is_camera_0(solved, given_result) -> None:
    _, samples, _, done = solved
    plain = calibrate_wand_floor(samples, None, params={"min_coverage": 0.0})
    assert plain.calibration is done.result.calibration and np.isnan(plain.lframe_misfit_mm)
    assert given_result["name"] == "wand" and given_result["options"] == {"min_coverage": 0.0}


def test_the_floor_params_lift_the_world(solved, given_result) -> None:
    _, samples, views, done = solved
    lifted = calibrate_wand_floor(samples, views, floor=WandFloorParams(floor_offset_mm=10.0))
    for up, ground in zip(lifted.calibration.cameras, done.calibration.cameras, strict=True):
        # The markers are 10 mm above the floor: the floor (and the world) 10 mm lower.
        assert up.center - ground.center == pytest.approx([0.0, 0.0, 10.0], abs=1e-6)


def test_a_floor_take_is_its_median_views(solved, given_result) -> None:
    _, samples, views, done = solved
    cameras = [SimpleNamespace(id=cid) for cid in samples.camera_ids]
    pois = [[v, v + 0.2, v - 0.2, v[:2]] for v in views]  # per camera, per frame
    out = calibrate_wand_take(samples, (SimpleNamespace(cameras=cameras), pois))
    assert out.lframe_misfit_mm == pytest.approx(done.lframe_misfit_mm, abs=0.05)


def test_a_floor_take_of_other_cameras_fails_first(solved, given_result) -> None:
    _, samples, views, _ = solved
    other = SimpleNamespace(cameras=[SimpleNamespace(id="camX")] * len(views))
    with pytest.raises(InputError, match="floor: the L-frame take must have the wand take's"):
        calibrate_wand_take(samples, (other, [[v] for v in views]), floor_source="floor")
    assert "observations" not in given_result  # nothing was calibrated
