"""compare() counts exactly, and evaluate_take runs a rendered take the way
``process`` does."""

from __future__ import annotations

import numpy as np

from openmocap_studio.cameras.synth_take import SynthTakeResult
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.pipeline.evaluation import compare, evaluate_take, visible_counts


def test_compare_counts_gross_swaps_and_coverage(walk4_short: SynthTakeResult) -> None:
    from openmocap_studio.io.calibration_file import read_calibration

    truth = read_trc(walk4_short.ground_truth_path)
    cal = read_calibration(walk4_short.calibration_path)
    exact = compare(truth, truth, cal)
    assert exact.rms_mm == 0.0 and exact.gross == 0 and exact.coverage == 1.0
    result = read_trc(walk4_short.ground_truth_path)
    result.xyz[3, 0] = truth.xyz[3, 1]  # marker 0 at marker 1's place: a swap
    result.xyz[5, 2] += 40.0  # 40 mm off, near nobody
    result.xyz[7, 3] = np.nan  # not reconstructed
    report = compare(result, truth, cal)
    assert (report.gross, report.swapped) == (2, 1)
    assert report.reconstructed == exact.reconstructed - 1
    seen = int(visible_counts(cal, truth)[7, 3] >= 2)
    assert report.reconstructed_of_visible == exact.reconstructed_of_visible - seen
    assert report.visible_2plus == exact.visible_2plus


def test_evaluate_take_writes_the_trc_and_compares_it(
    walk4_short: SynthTakeResult, tmp_path
) -> None:
    out = tmp_path / "out.trc"
    result = evaluate_take(walk4_short.take_dir, out)  # the take's own labels.json
    labels = read_labels(walk4_short.labels_path)
    assert result.trc.names == list(labels.names) == read_trc(out).names
    assert result.trc.n_frames == result.summary.frames == 20
    assert result.report.gross == 0 and result.report.coverage > 0.95
    assert result.seconds > 0.0
    # Given labels win over the file's: one marker clicked, one marker written.
    first = labels.names[0]
    one = InitialLabels(
        labels.frame,
        {
            cam: tuple(c for c in clicks if c.name == first)
            for cam, clicks in labels.cameras.items()
        },
    )
    single = evaluate_take(walk4_short.take_dir, tmp_path / "one.trc", one)
    assert single.trc.names == [first]
