"""Trackers that know frame indices: frames left out between updates are predicted over."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_sim import HEIGHT, WIDTH, run

from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker
from openmocap_studio.pipeline.tracking import _kernels as kernels

TRACKER_NAMES = ["alpha-beta", "kalman"]
VEL = np.array([6.0, 2.0])  # px per frame


def crossing_paths() -> tuple[np.ndarray, list[str]]:
    """Twelve markers on curved paths, some crossing, over 40 frames."""
    t = np.arange(40, dtype=np.float64)[:, None]
    k = np.arange(12, dtype=np.float64)[None, :]
    x = 320 + 150 * np.cos(0.05 * t + k) + 4 * k
    y = 240 + 100 * np.sin(0.07 * t * (1 + 0.1 * k) + 2 * k)
    return np.stack([x, y], axis=2), [f"m{i}" for i in range(12)]


def started(name: str, **params: object) -> AbstractTracker:
    """One label "m" on a marker moving at VEL, tracked on frames 0..2."""
    trk = TRACKERS.create(name, **params)
    trk.reset(WIDTH, HEIGHT)
    start = np.array([100.0, 200.0])
    trk.update(POIs(start[None]), index=0)
    assert trk.set_label("m", *start)
    for i in (1, 2):
        trk.update(POIs((start + VEL * i)[None]), index=i)
    return trk


def at(trk: AbstractTracker, name: str) -> tuple[np.ndarray, int]:
    t = trk.current()
    k = t.names.index(name)
    return t.xy[k], int(t.poi_index[k])


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_constant_velocity_marker_stays_on_its_poi_across_skipped_frames(name: str) -> None:
    """Frames 3-5, 7, 9-13, 15-16 and 18-19 left out: each time the marker is where
    ``steps`` frames at its velocity put it, and decoys sit where one frame would put
    it and 15 px below: the label never leaves its marker."""
    trk = started(name)
    start = np.array([100.0, 200.0])
    for i in (6, 8, 14, 17, 20):
        true = start + VEL * i
        one_step = at(trk, "m")[0] + VEL  # where a tracker counting updates looks
        trk.update(POIs([one_step, true, one_step + np.array([0.0, 15.0])]), index=i)
        xy, poi = at(trk, "m")
        assert poi == 1, f"frame {i}"
        assert np.allclose(xy, true, atol=1e-6)
    # The velocity is px per frame, not per update.
    nxt = trk._pos[0] + trk._vel[0]
    assert np.allclose(nxt, start + VEL * 21, atol=0.5)


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_without_index_every_update_is_one_frame(name: str) -> None:
    """The same frames without indices: the label goes to the decoy one frame ahead
    (today's behaviour, kept for callers that pass no index)."""
    trk = started(name)
    start = np.array([100.0, 200.0])
    true = start + VEL * 8
    one_step = at(trk, "m")[0] + VEL
    trk.update(POIs([one_step, true]))
    assert at(trk, "m")[1] == 0


def test_alpha_beta_prediction_and_velocity_over_steps() -> None:
    trk = TRACKERS.create("alpha-beta", alpha=0.5, beta=0.4)
    pos, vel, ext = np.array([[10.0, 20.0]]), np.array([[2.0, -1.0]]), np.zeros((1, 0))
    p, v, _ = trk._predict(pos, vel, ext, 4)
    assert p.tolist() == [[18.0, 16.0]] and v.tolist() == vel.tolist()
    z = np.array([[22.0, 16.0]])  # 4 px further along x after 4 frames: +1 px/frame
    p2, v2, _ = trk._measure(p, v, ext, z, 4)
    assert np.allclose(p2, [[20.0, 16.0]])
    assert np.allclose(v2, [[2.0 + 0.4 * 4.0 / 4, -1.0]])
    # One step: the very floats of pos + vel and vel + beta * residual.
    p1, _, _ = trk._predict(pos, vel, ext, 1)
    assert p1.tobytes() == (pos + vel).tobytes()
    _, v1, _ = trk._measure(pos, vel, ext, z, 1)
    assert v1.tobytes() == (vel + 0.4 * (z - pos)).tobytes()


@pytest.mark.parametrize("steps", [2, 3, 7, 12])
def test_kalman_steps_are_the_one_frame_model_repeated(steps: int) -> None:
    rng = np.random.default_rng(steps)
    m = 50
    pos, vel = rng.normal(0, 300, (m, 2)), rng.normal(0, 5, (m, 2))
    cov = np.abs(rng.normal(0, 10, (m, 3)))
    cov[:, 1] = 0.3 * np.sqrt(cov[:, 0] * cov[:, 2])  # a valid covariance
    q2 = 3.0**2
    p, v, c = pos, vel, cov
    for _ in range(steps):
        p, v, c = kernels.kalman_predict(p, v, c, q2, 1)
    got = kernels.kalman_predict(pos, vel, cov, q2, steps)
    assert np.allclose(got[0], p, rtol=0, atol=1e-9)
    assert got[1].tobytes() == v.tobytes()
    assert np.allclose(got[2], c, rtol=1e-12)
    # Process noise grows as the frames since: T³/3 - T/12 (position), T (velocity).
    zero = kernels.kalman_predict(pos, vel, np.zeros((m, 3)), q2, steps)[2]
    t = float(steps)
    assert np.allclose(zero[0], [q2 * (t**3 / 3 - t / 12), q2 * t * t / 2, q2 * t])


def test_kalman_gate_grows_with_the_frames_left_out() -> None:
    """A coasting Kalman label's gate widens with the frames since its last POI."""
    one = started("kalman")
    four = started("kalman")
    one.update(POIs(np.zeros((0, 2))), index=3)
    four.update(POIs(np.zeros((0, 2))), index=6)
    g1 = one._gate(one._pos, one._vel, one._extra)[0][0]
    g4 = four._gate(four._pos, four._vel, four._extra)[0][0]
    assert g4 > 2 * g1


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_coast_counts_frames(name: str) -> None:
    """max_coast_frames 5: a label without a POI at frame 6 (4 frames after its last
    POI at 2) is kept, coast 4; at frame 8 (6 frames) it is dropped: two updates,
    not six."""
    trk = started(name, max_coast_frames=5)
    trk.update(POIs(np.zeros((0, 2))), index=6)
    assert trk.labels == ["m"] and trk._coast.tolist() == [4]
    trk.update(POIs(np.zeros((0, 2))), index=8)
    assert trk.labels == []


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_a_poi_taken_away_after_a_gap_coasts_in_frames(name: str) -> None:
    """correct() taking a label's POI after 3 frames left out: the old holder coasts
    with 4 frames since its last POI."""
    trk = started(name)
    start = np.array([100.0, 200.0])
    true = start + VEL * 6
    other = np.array([400.0, 100.0])
    trk.update(POIs([true, other]), index=6)
    trk.set_label("o", *other)
    trk.update(POIs([true + VEL, other]), index=7)
    trk.update(POIs([true + VEL * 5, other]), index=11)
    trk.correct("o", *(true + VEL * 5))  # the 3D says "o" is on m's POI
    k = trk.labels.index("m")
    assert trk._coast[k] == 4 and trk._poi[k] == -1


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_correct_velocity_from_anchors_in_frames(name: str) -> None:
    """Two corrections 5 frames apart (one update between them): the velocity is the
    motion over 5 frames, per frame."""
    trk = started(name)
    trk.correct("m", 112.0, 204.0)
    trk.update(POIs(np.zeros((0, 2))), index=7)
    trk.correct("m", 142.0, 214.0)
    k = trk.labels.index("m")
    assert np.allclose(trk._vel[k], [6.0, 2.0])


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_wider_hint_gates_over_skipped_frames(name: str) -> None:
    """A sure hint 9 px off its marker: outside the 6 px gate one frame ahead, inside
    it two frames ahead (12 px)."""
    for gap, found in ((1, False), (2, True)):
        trk = started(name, hint_radius_px=6.0)
        true = np.array([100.0, 200.0]) + VEL * (2 + gap)
        hint = {"m": (true[0] + 9.0, true[1])}
        trk.update(POIs([true, [500.0, 400.0]]), hint, index=2 + gap)
        assert (at(trk, "m")[1] == 0) is found


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_consecutive_indices_are_the_updates_without_index(name: str) -> None:
    """Indices one apart (the capture with nothing left out) give every float that
    updates without an index give."""
    paths, names = crossing_paths()
    hints = lambda t, truth: {n: tuple(truth[k] + 0.3) for k, n in enumerate(names)}  # noqa: E731
    plain = run(TRACKERS.create(name), paths, names, hints=hints)

    class Indexed:
        def __init__(self) -> None:
            self.trk = TRACKERS.create(name)
            self.i = 100

        def __getattr__(self, attr: str):
            return getattr(self.trk, attr)

        def update(self, pois, hints=None):
            self.i += 1
            return self.trk.update(pois, hints, index=self.i)

    indexed = run(Indexed(), paths, names, hints=hints)  # type: ignore[arg-type]
    for a, b in zip(plain, indexed, strict=True):
        assert a.tracked.names == b.tracked.names
        assert a.tracked.xy.tobytes() == b.tracked.xy.tobytes()
        assert a.tracked.poi_index.tolist() == b.tracked.poi_index.tolist()


def test_going_back_or_repeating_an_index_is_one_frame() -> None:
    trk = started("alpha-beta")
    before = at(trk, "m")[0].copy()
    trk.update(POIs((before + VEL)[None]), index=1)  # back to frame 1 (a seek)
    assert at(trk, "m")[1] == 0
    assert trk._steps == 1


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_a_jump_longer_than_any_coast_is_one_frame(name: str) -> None:
    """A seek 50 frames ahead (max_coast_frames 10): not predicted over (the label
    would be 300 px away and dropped), the label looks where it was, as before."""
    trk = started(name, max_coast_frames=10)
    here = at(trk, "m")[0].copy()
    trk.update(POIs((here + VEL)[None]), index=52)
    assert at(trk, "m")[1] == 0
    assert trk._steps == 1
    trk.update(POIs((here + VEL * 5)[None]), index=56)  # then 4 frames: predicted over
    assert trk._steps == 4 and at(trk, "m")[1] == 0
