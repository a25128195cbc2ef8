"""Compile (or load from numba's cache) every tracking kernel before a capture.

The kernels of :mod:`._kernels` are compiled on first use, for the argument types
of that use: 7 to 14 s holding the interpreter lock on a machine without numba's
cache, a stalled live capture if that first use is a camera frame. Which kernels
a capture reaches depends on the tracker configured (the Kalman kernels), on the
frame (two labels wanting one POI: the competing-group search; a close call: the
solver's matrix) and on the hints (a mapping of tuples, or arrays). Here each one
is reached through the trackers' own code, with the argument types of the hot
path, whatever tracker a capture will use.
"""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.tracking.alpha_beta import AlphaBetaTracker
from openmocap_studio.pipeline.tracking.association import associate
from openmocap_studio.pipeline.tracking.base import HintArray
from openmocap_studio.pipeline.tracking.kalman import KalmanTracker


def _drive(tracker: AlphaBetaTracker | KalmanTracker) -> None:
    """A few frames of two labelled markers through ``tracker``: hints as arrays and
    as tuples (sure and unsure), a label taken up from its hint, two labels wanting
    one POI, a frame with no POI, frames left out."""
    tracker.reset(640, 480)
    a, b, c = np.array([100.0, 100.0]), np.array([130.0, 100.0]), np.array([300.0, 200.0])
    tracker.update(POIs(np.stack([a, b, c])), index=0)
    tracker.set_label("a", *a)
    tracker.set_label("b", *b)
    step = np.array([1.0, 0.5])
    hints = HintArray(("a", "b"), np.stack([a + step, b + step]), np.array([np.nan, 12.0]))
    tracker.update(POIs(np.stack([a + step, b + step, c])), hints, index=1)
    # A mapping of tuples, a label not held (taken up at its free POI), frames left out.
    near = {"a": (*(a + 3 * step),), "b": (*(b + 3 * step), 12.0), "c": (*c,)}
    tracker.update(POIs(np.stack([a + 3 * step, b + 3 * step, c])), near, index=3)
    # Two labels, one POI between them.
    tracker.update(POIs(((a + b) / 2 + 4 * step)[None]), index=4)
    tracker.update(POIs(np.zeros((0, 2))), index=5)
    tracker.correct("a", *(a + 6 * step))


def warm_up_kernels() -> None:
    """Run every compiled tracking kernel once (compiled, or loaded from numba's
    cache) with the argument types the trackers give them: call before a capture.
    The capture stage's and the reprojection's kernels (pipeline/capture/_kernels.py,
    pipeline/reconstruction/_kernels.py) too."""
    from openmocap_studio.pipeline.capture import _kernels as capture_kernels
    from openmocap_studio.pipeline.reconstruction import _kernels as reconstruction_kernels
    from openmocap_studio.pipeline.tracking import _kernels

    capture_kernels.warm_up()
    reconstruction_kernels.warm_up()

    # A tie: the competing-group search cannot call it, the solver's matrix is built.
    associate(np.zeros((2, 2)), np.full(2, 5.0), np.array([[1.0, 0.0], [-1.0, 0.0]]))
    # A clear conflict: the competing-group search settles it.
    associate(np.array([[0.0, 0.0], [3.0, 0.0]]), np.full(2, 5.0), np.array([[0.5, 0.0]]))
    for cls in (AlphaBetaTracker, KalmanTracker):
        _drive(cls())
    # The group search's helpers are inlined into their callers' compiled code; a
    # caller loaded from the cache leaves them uncompiled, so they are called too.
    parent = np.arange(2, dtype=np.int64)
    _kernels._root(parent, 1)
    allowed = np.ones((1, 1), np.bool_)
    _kernels._solve_components(
        np.zeros((1, 1)), allowed, np.ones(1, np.int64), 1.0, 1e-9, np.full(1, -1, np.int64)
    )
