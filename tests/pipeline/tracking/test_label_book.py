"""Label bookkeeping shared by the trackers: clicks, corrections, removal, parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker, AlphaBetaTracker
from openmocap_studio.pipeline.tracking.kalman import KalmanTracker

TRACKER_NAMES = ["alpha-beta", "kalman"]
THREE = POIs([[100.0, 100.0], [200.0, 100.0], [300.0, 100.0]])


def started(name: str, pois: POIs = THREE) -> AbstractTracker:
    trk = TRACKERS.create(name)
    trk.reset(640, 480)
    trk.update(pois)
    return trk


def test_registered_names() -> None:
    assert TRACKERS.get("alpha-beta") is AlphaBetaTracker
    assert TRACKERS.get("kalman") is KalmanTracker


def test_default_parameters_are_the_originals() -> None:
    trk = AlphaBetaTracker()
    assert (trk.params.alpha, trk.params.beta, trk.params.search_radius) == (1.0, 0.8, 5.0)
    trk.reset(640, 480)
    assert trk.search_radius_px == pytest.approx(0.05 * math.hypot(640, 480))  # 40 px
    assert KalmanTracker().params.search_radius == 5.0


@pytest.mark.parametrize(
    ("cls", "bad"),
    [
        (AlphaBetaTracker, {"alpha": 0.0}),
        (AlphaBetaTracker, {"beta": 2.5}),  # unstable with alpha 1 (needs beta < 2)
        (AlphaBetaTracker, {"search_radius": -1.0}),
        (AlphaBetaTracker, {"search_radius": 150.0}),
        (AlphaBetaTracker, {"max_coast_frames": 2.5}),
        (KalmanTracker, {"r": 0.0}),
        (KalmanTracker, {"hint_radius_px": float("nan")}),
    ],
)
def test_bad_parameters_raise(cls: type, bad: dict) -> None:
    with pytest.raises(InputError):
        cls(**bad)
    trk = cls()
    with pytest.raises(InputError):
        trk.update_params(**bad)


def test_update_before_reset_raises() -> None:
    with pytest.raises(InputError, match="reset"):
        AlphaBetaTracker().update(THREE)
    with pytest.raises(InputError):
        AlphaBetaTracker().reset(0, 480)


def test_alpha_beta_equations() -> None:
    trk = started("alpha-beta")
    trk.update_params(alpha=0.5, beta=0.25)
    assert trk.set_label("A", 100, 100)
    out = trk.update(POIs([[104.0, 100.0]]))  # prediction 100 (v = 0): residual 4
    assert out.xy[0].tolist() == [102.0, 100.0]  # x + alpha r
    out = trk.update(POIs([[104.0, 100.0]]))  # prediction 102 + 1 = 103: residual 1
    assert out.xy[0].tolist() == pytest.approx([103.5, 100.0])


def test_kalman_learns_velocity_and_narrows_its_gate() -> None:
    trk = started("kalman", POIs([[100.0, 100.0]]))
    trk.set_label("A", 100, 100)
    for t in range(1, 40):
        out = trk.update(POIs([[100.0 + 3 * t, 100.0 + t]]))
    assert out.xy[0] == pytest.approx([217.0, 139.0], abs=0.01)
    assert trk._vel[0] == pytest.approx([3.0, 1.0], abs=0.01)
    gate, sigma = trk._gate(*trk._predict(trk._pos, trk._vel, trk._extra))
    assert 5 < gate[0] < 20 and gate[0] == pytest.approx(5 * sigma[0])  # not the 40 px radius


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_set_label_renames_and_never_duplicates(tracker: str) -> None:
    trk = started(tracker)
    assert trk.set_label("A", 101, 99)
    assert trk.set_label("B", 199, 101)
    assert trk.labels == ["A", "B"]
    assert trk.set_label("A", 200, 100)  # B's POI is now A; B is gone, A left POI 0
    now = trk.current()
    assert now.names == ("A",)
    assert now.poi_index.tolist() == [1]
    assert trk.set_label("C", 300, 100)
    assert trk.set_label("C", 100, 100)  # C moves to POI 0
    now = trk.current()
    assert dict(zip(now.names, now.poi_index.tolist(), strict=True)) == {"A": 1, "C": 0}
    out = trk.update(THREE)
    assert len(set(out.names)) == len(out.names) == 2
    assert sorted(out.poi_index.tolist()) == [0, 1]


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_click_far_from_every_poi_changes_nothing(tracker: str) -> None:
    trk = started(tracker)
    assert trk.set_label("A", 100, 100)
    assert not trk.set_label("B", 150, 150)
    assert not trk.set_label("A", 500, 400)
    assert trk.labels == ["A"]
    assert trk.current().poi_index.tolist() == [0]
    fresh = TRACKERS.create(tracker)
    fresh.reset(640, 480)
    assert not fresh.set_label("A", 100, 100)  # no frame yet


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_renamed_marker_keeps_its_velocity(tracker: str) -> None:
    trk = started(tracker, POIs([[100.0, 100.0]]))
    trk.set_label("A", 100, 100)
    for t in range(1, 10):
        trk.update(POIs([[100.0 + 5 * t, 100.0]]))
    assert trk.set_label("Z", 145, 100)
    assert trk.labels == ["Z"]
    out = trk.update(POIs([[150.0, 100.0], [145.0, 100.0]]))
    assert out.poi_index.tolist() == [0]  # it still moves: the marker ahead, not the old spot


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_correct_takes_the_poi_from_another_label(tracker: str) -> None:
    trk = started(tracker)
    trk.set_label("A", 100, 100)
    trk.set_label("B", 200, 100)
    trk.update(THREE)
    trk.correct("A", 201, 100)  # within hint_radius_px of B's POI
    now = trk.current()
    got = dict(zip(now.names, now.poi_index.tolist(), strict=True))
    assert got == {"A": 1, "B": -1}  # B coasts from its prediction
    assert np.allclose(now.xy[now.names.index("B")], [200, 100])
    # Next frame B's hint (its 3D reprojection) puts it on the POI the 3D says.
    out = trk.update(THREE, {"B": (100.2, 100.0)})
    assert dict(zip(out.names, out.poi_index.tolist(), strict=True)) == {"A": 1, "B": 0}


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_correct_without_a_poi_coasts_from_the_point(tracker: str) -> None:
    trk = started(tracker)
    trk.set_label("A", 100, 100)
    trk.correct("A", 150, 120)
    now = trk.current()
    assert now.poi_index.tolist() == [-1]
    assert now.xy.tolist() == [[150.0, 120.0]]
    trk.correct("N", 300, 100)  # a label not held is added on its POI
    assert dict(zip(trk.current().names, trk.current().poi_index.tolist(), strict=True)) == {
        "A": -1,
        "N": 2,
    }
    with pytest.raises(InputError):
        trk.correct("A", float("nan"), 1.0)


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_correct_velocity_from_the_previous_correction(tracker: str) -> None:
    trk = started(tracker, POIs([[100.0, 100.0]]))
    trk.set_label("A", 100, 100)
    trk.update(POIs([[200.0, 100.0]]))
    trk.correct("A", 200, 100)  # first correction: velocity 0
    assert trk._vel[0].tolist() == [0.0, 0.0]
    trk.update(POIs([[300.0, 100.0]]))
    trk.update(POIs([[206.0, 103.0]]))
    trk.correct("A", 206, 103)  # 2 frames after the last one at (200, 100)
    assert trk._vel[0].tolist() == pytest.approx([3.0, 1.5])
    out = trk.update(POIs([[209.0, 104.5], [220.0, 104.0]]))
    assert out.poi_index.tolist() == [0]


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_remove_clear_and_reset(tracker: str) -> None:
    trk = started(tracker)
    for name, x in (("A", 100), ("B", 200), ("C", 300)):
        trk.set_label(name, x, 100)
    trk.remove_label("B")
    trk.remove_label("nobody")
    assert trk.labels == ["A", "C"]
    out = trk.update(THREE)
    assert dict(zip(out.names, out.poi_index.tolist(), strict=True)) == {"A": 0, "C": 2}
    assert out.unlabelled.tolist() == [1]
    trk.clear_labels()
    assert trk.labels == [] and trk.update(THREE).names == ()
    trk.set_label("A", 100, 100)
    trk.reset(320, 240)
    assert trk.labels == []
    assert trk.search_radius_px == pytest.approx(20.0)
    assert not trk.set_label("A", 100, 100)  # reset forgets the last frame too


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_non_finite_hints_are_ignored_and_bad_ones_raise(tracker: str) -> None:
    trk = started(tracker)
    trk.set_label("A", 100, 100)
    out = trk.update(THREE, {"A": (float("nan"), 1.0), "B": (float("inf"), 0.0)})
    assert out.names == ("A",) and out.poi_index.tolist() == [0]
    with pytest.raises(InputError):
        trk.update(THREE, {"A": (1.0, 2.0, 3.0, 4.0)})
    with pytest.raises(InputError):
        trk.update(THREE, {"A": "xy"})


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_an_unsure_hint_keeps_the_wide_search_and_starts_no_label(tracker: str) -> None:
    """(x, y, radius): the 3D position of a marker whose velocity is unknown. A held
    label searches that far around it; a label not held is not started from it."""
    trk = started(tracker)
    trk.set_label("A", 100, 100)
    far = POIs(np.add(THREE.xy, [9.0, 0.0]))  # the marker moved 9 px: out of a sure hint's gate
    out = trk.update(far, {"A": (100.0, 100.0, float("inf")), "Z": (200.0, 200.0, 1e9)})
    assert out.names == ("A",) and out.poi_index.tolist() == [0]


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_fifty_labels_sixty_pois_update_under_a_millisecond(tracker: str) -> None:
    import time

    rng = np.random.default_rng(0)
    truth = rng.uniform(0, [640, 480], (60, 2))
    trk = started(tracker, POIs(truth))
    for k in range(50):
        assert trk.set_label(f"M{k}", *truth[k])
    hints = {f"M{k}": (float(x), float(y)) for k, (x, y) in enumerate(truth[:50])}
    frames = [POIs(truth + rng.normal(0, 0.2, truth.shape)) for _ in range(60)]
    times = []
    for k, pois in enumerate(frames):
        t0 = time.perf_counter()
        out = trk.update(pois, hints if k % 2 else None)
        times.append(time.perf_counter() - t0)
    assert out.poi_index.tolist() == list(range(50))
    median_ms = 1e3 * float(np.median(times))
    print(f"{tracker} update 50 labels x 60 POIs: {median_ms:.3f} ms")
    assert median_ms < 1.0
