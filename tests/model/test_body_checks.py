"""Rigid bodies a labeller can tell apart: distinguishability and the load-time checks."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from openmocap_studio.errors import InputError
from openmocap_studio.model.body_checks import (
    MIN_SEPARATION_MM,
    check_rigid_bodies,
    distinguishability,
    off_line_distance,
)
from openmocap_studio.model.marker_set import RIGID_TOLERANCE_MM, MarkerSet, Segment

# An asymmetric 5-marker body, mm.
BODY = np.array(
    [[0.0, 0.0, 0.0], [120.0, 0.0, 0.0], [0.0, 80.0, 0.0], [30.0, 40.0, 60.0], [90.0, 70.0, 20.0]]
)


def _set(*bodies: tuple[str, np.ndarray]) -> MarkerSet:
    names: list[str] = []
    positions: list[np.ndarray] = []
    segments: list[Segment] = []
    for body, pos in bodies:
        members = [f"{body}_{k}" for k in range(len(pos))]
        names += members
        positions.append(pos)
        segments.append(Segment(body, tuple(members), rigid=True))
    return MarkerSet(tuple(names), np.vstack(positions), tuple(segments))


def _moved(pos: np.ndarray, seed: int) -> np.ndarray:
    rot = Rotation.random(random_state=seed).as_matrix()
    return pos @ rot.T + np.array([500.0, -200.0, 1000.0])


def test_separation_is_zero_for_copies_and_subsets() -> None:
    assert distinguishability(BODY, BODY) == 0.0
    shuffled = _moved(BODY, 1)[[3, 0, 4, 2, 1]]
    assert distinguishability(BODY, shuffled) == pytest.approx(0.0, abs=1e-9)
    assert distinguishability(BODY[:4], shuffled) == pytest.approx(0.0, abs=1e-9)
    assert distinguishability(shuffled, BODY[[1, 3, 4]]) == pytest.approx(0.0, abs=1e-9)


def test_separation_is_the_smallest_worst_distance_difference() -> None:
    # One marker moved 10 mm along a line away from the others' plane changes some
    # distances by up to 10 mm; no other correspondence does better for this body.
    other = BODY.copy()
    other[3, 2] += 10.0
    got = distinguishability(BODY, other)
    assert 0.0 < got <= 10.0 + 1e-9
    diffs = np.abs(
        np.linalg.norm(BODY[:, None] - BODY[None], axis=-1)
        - np.linalg.norm(other[:, None] - other[None], axis=-1)
    )
    assert got == pytest.approx(diffs.max())  # the identity correspondence is the best


def test_identical_bodies_are_refused_naming_both() -> None:
    with pytest.raises(InputError) as err:
        check_rigid_bodies(_set(("drone1", BODY), ("drone2", BODY.copy())), source="set.json")
    message = str(err.value)
    assert message.startswith("set.json: ")
    assert "'drone1'" in message and "'drone2'" in message
    assert re.search(r"by 0\.00 mm where \d+\.\d+ mm is needed", message), message


def test_moved_and_rotated_copy_is_refused() -> None:
    with pytest.raises(InputError, match="'a' and 'b' cannot be told apart"):
        check_rigid_bodies(_set(("a", BODY), ("b", _moved(BODY, 7)[[4, 2, 0, 1, 3]])))


def test_mirror_image_is_refused() -> None:
    # Distances do not tell a body from its mirror image (a labeller sees only them).
    mirrored = BODY * [-1.0, 1.0, 1.0]
    assert distinguishability(BODY, mirrored) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(InputError, match="cannot be told apart"):
        check_rigid_bodies(_set(("left", BODY), ("right", mirrored)))


def test_subset_body_is_refused() -> None:
    with pytest.raises(InputError) as err:
        check_rigid_bodies(_set(("big", BODY), ("small", _moved(BODY, 3)[[0, 2, 3, 4]])))
    assert "'small' matches 4 of the 5 markers of 'big'" in str(err.value)


def test_clearly_different_bodies_are_accepted() -> None:
    other = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0], [0.0, 150.0, 0.0], [60.0, 60.0, 110.0]])
    check_rigid_bodies(_set(("a", BODY), ("b", other), ("c", BODY[:3] * 2.5)))


def test_needed_separation_follows_the_rigid_tolerance() -> None:
    assert pytest.approx(2 * RIGID_TOLERANCE_MM) == MIN_SEPARATION_MM
    other = BODY.copy()
    other[3, 2] += 4.0  # changes distances by less than twice the tolerance
    with pytest.raises(InputError, match="cannot be told apart"):
        check_rigid_bodies(_set(("a", BODY), ("b", other)))
    check_rigid_bodies(
        _set(("a", BODY), ("b", other)), min_separation_mm=1.0, min_separation_fraction=0
    )


def test_body_shape_is_checked() -> None:
    with pytest.raises(InputError, match="'pair' has 2 marker"):
        check_rigid_bodies(_set(("pair", BODY[:2])))
    line = np.array([[0.0, 0, 0], [100.0, 0, 0], [250.0, 0.5, 0]])
    assert off_line_distance(line) < 1.0
    with pytest.raises(InputError, match="'wand': its markers are collinear"):
        check_rigid_bodies(_set(("wand", line)))
    holes = BODY.copy()
    holes[2] = np.nan
    with pytest.raises(InputError, match=r"'b': marker\(s\) b_2 have no \"position\""):
        check_rigid_bodies(_set(("b", holes)))


def test_eight_marker_bodies_are_quick() -> None:
    import time

    rng = np.random.default_rng(0)
    a, b = rng.uniform(-100, 100, (8, 3)), rng.uniform(-100, 100, (8, 3))
    start = time.perf_counter()
    assert distinguishability(a, b) > 10.0
    assert distinguishability(a, a[::-1]) == pytest.approx(0.0, abs=1e-9)
    assert time.perf_counter() - start < 2.0
