"""Fitting names to points by their pair distances (pipeline/labelling/fit.py)."""

from __future__ import annotations

import numpy as np

from openmocap_studio.pipeline.labelling.fit import name_costs, refine_by_swaps

#: A foot and a knee, mm.
LAYOUT = np.array(
    [(0.0, 0.0, 0.0), (110.0, 10.0, 20.0), (150.0, 50.0, 0.0), (180.0, 0.0, 0.0), (0, 0, 400)]
)


def _moments(spread_mm: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    mean = np.linalg.norm(LAYOUT[:, None] - LAYOUT[None], axis=2)
    sd = np.full(mean.shape, spread_mm)
    np.fill_diagonal(mean, np.nan)
    np.fill_diagonal(sd, np.nan)
    return mean, sd


def test_a_swap_is_undone_only_when_it_gains_enough() -> None:
    mean, sd = _moments()
    swapped = {0: 0, 1: 3, 2: 2, 3: 1, 4: 4}  # names 1 and 3 on each other's points
    right = {s: s for s in range(5)}
    assert refine_by_swaps(mean, sd, swapped, LAYOUT) == right
    # The swap gains several hundred squared spreads; asking for more keeps it
    # (and, with the misfits kept, every name where it was).
    here = name_costs(mean, sd, swapped, LAYOUT)
    assert here[1] > 10 and here[3] > 10
    kept = refine_by_swaps(mean, sd, swapped, LAYOUT, min_gain=1e6, max_misfit=np.inf)
    assert kept == swapped
    # Points where the names fit: nothing to gain, whatever the threshold.
    assert refine_by_swaps(mean, sd, right, LAYOUT, min_gain=0.5) == right


def test_a_name_that_fits_nowhere_is_dropped_unless_every_misfit_is_kept() -> None:
    mean, sd = _moments()
    points = LAYOUT.copy()
    points[4] += (0.0, 300.0, 0.0)  # the knee's point is 300 mm off
    placed = {s: s for s in range(5)}
    assert 4 not in refine_by_swaps(mean, sd, placed, points)
    assert refine_by_swaps(mean, sd, placed, points, max_misfit=np.inf) == placed
