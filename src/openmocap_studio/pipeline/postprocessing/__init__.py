"""Post-processing of whole trajectories: gap filling, spike removal, low-pass.

Every operation takes ``MarkerTrajectories`` and returns new ones (the input is
left as it was, so the studio can undo) with a :class:`ChangeReport` of what
changed.
"""

from openmocap_studio.pipeline.postprocessing.filters import lowpass
from openmocap_studio.pipeline.postprocessing.gaps import (
    fill_gaps_rigid,
    fill_gaps_spline,
    find_gaps,
    rigidity,
)
from openmocap_studio.pipeline.postprocessing.report import ChangeReport
from openmocap_studio.pipeline.postprocessing.spikes import remove_spikes

__all__ = [
    "ChangeReport",
    "fill_gaps_rigid",
    "fill_gaps_spline",
    "find_gaps",
    "lowpass",
    "remove_spikes",
    "rigidity",
]
