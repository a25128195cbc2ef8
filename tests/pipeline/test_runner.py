"""The whole pipeline on a synthetic take of a real walking capture, against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.cameras.synth_take import SynthTakeResult
from openmocap_studio.errors import InputError
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.labels import InitialLabels, LabelClick
from openmocap_studio.pipeline.evaluation import evaluate_take
from openmocap_studio.pipeline.runner import (
    PipelineSettings,
    run_take,
    validate_inputs,
)


def process(take: SynthTakeResult, out, settings: PipelineSettings | None = None):
    result = evaluate_take(take.take_dir, out, settings=settings)
    return result.summary, result.report


def test_walk_4_cameras_accuracy(walk4_take: SynthTakeResult, tmp_path) -> None:
    summary, report = process(walk4_take, tmp_path / "out.trc")
    assert summary.frames == 151
    # Measured: RMS 0.34 mm, max 7.1 mm, 0 gross, 99.9 % coverage. (94.8 % while a name
    # clicked in one camera spread only where three views agreed: the two markers
    # seen alone by just one other camera stayed unplaced.)
    assert report.rms_mm <= 1.0, report.summary()
    assert report.gross == 0, report.summary()
    assert report.swapped == 0, report.summary()
    assert report.coverage >= 0.99, report.summary()


def test_feedback_is_what_prevents_swaps(walk4_take: SynthTakeResult, tmp_path) -> None:
    """Without the 3D → 2D feedback (plain per-camera trackers and triangulation) the same
    take has gross errors; with it, none (the test above)."""
    _, report = process(walk4_take, tmp_path / "plain.trc", PipelineSettings(feedback=False))
    assert report.gross > 0


def test_every_frame_written_with_names(walk4_short: SynthTakeResult, tmp_path) -> None:
    out = tmp_path / "short.trc"
    summary, _ = process(walk4_short, out)
    trc = read_trc(out)
    assert trc.n_frames == summary.frames == 20
    assert trc.names == list(read_labels(walk4_short.labels_path).names)
    assert np.allclose(trc.time_s, np.arange(20) / 60.0, atol=1e-6)
    assert summary.timings.count["detect"] == 20 * 4
    assert set(summary.dropped_frames.values()) == {0}


def test_dropped_frame_file_is_a_gap_not_an_end(walk4_short: SynthTakeResult, tmp_path) -> None:
    import shutil

    take_dir = tmp_path / "take"
    shutil.copytree(walk4_short.take_dir, take_dir)
    (take_dir / "cam0" / "000005.png").unlink()
    info = read_take(take_dir)
    cal = read_calibration(take_dir / "calibration.json")
    labels = read_labels(take_dir / "labels.json")
    summary = run_take(info, cal, labels)
    full = run_take(read_take(walk4_short.take_dir), cal, labels)
    assert summary.frames == 20
    assert summary.dropped_frames["cam0"] == 1
    # Only that frame of that camera is missing: the others carry every marker on.
    assert summary.reconstructed >= full.reconstructed - len(labels.names)


def test_damaged_frame_file_is_a_dropped_frame(walk4_short: SynthTakeResult, tmp_path) -> None:
    import shutil

    from openmocap_studio.errors import DamagedFrameError

    take_dir = tmp_path / "take"
    shutil.copytree(walk4_short.take_dir, take_dir)
    cal = read_calibration(take_dir / "calibration.json")
    labels = read_labels(take_dir / "labels.json")
    (take_dir / "cam0" / "000005.png").unlink()
    missing = run_take(read_take(take_dir), cal, labels, on_damaged=lambda e: None)
    damaged = take_dir / "cam2" / "000007.png"
    damaged.write_bytes(damaged.read_bytes()[:100])
    told: list[DamagedFrameError] = []
    summary = run_take(read_take(take_dir), cal, labels, on_damaged=told.append)
    assert [(e.camera_id, e.index, e.path) for e in told] == [("cam2", 7, damaged)]
    assert summary.damaged_frames == {"cam0": 0, "cam1": 0, "cam2": 1, "cam3": 0}
    assert summary.damaged_paths == [damaged] and summary.damaged_total == 1
    # Counted with the dropped frames (the missing file of cam0 and the damaged one).
    assert summary.dropped_frames == {"cam0": 1, "cam1": 0, "cam2": 1, "cam3": 0}
    assert missing.damaged_total == 0 and missing.dropped_frames["cam2"] == 0
    assert summary.frames == 20
    assert summary.reconstructed >= missing.reconstructed - len(labels.names)
    with pytest.raises(DamagedFrameError, match=r"cam2/000007.png: cannot be decoded"):
        run_take(read_take(take_dir), cal, labels, strict=True)


def test_inputs_that_do_not_belong_together(walk4_short: SynthTakeResult) -> None:
    info = read_take(walk4_short.take_dir)
    cal = read_calibration(walk4_short.calibration_path)
    labels = read_labels(walk4_short.labels_path)
    with pytest.raises(InputError, match="has no camera 'cam3'"):
        validate_inputs(info, cal.subset(["cam0", "cam1", "cam2"]), labels, "cal.json")
    bad = InitialLabels(0, {"cam9": (LabelClick("A", 1.0, 2.0),)})
    with pytest.raises(InputError, match="cam9"):
        validate_inputs(info, cal, bad, "cal.json", "labels.json")
    late = InitialLabels(99, labels.cameras)
    with pytest.raises(InputError, match="past the take's last frame"):
        validate_inputs(info, cal, late)


def test_warm_up_runs_the_whole_engine_on_made_up_points() -> None:
    """warm_up names and places its made-up points in every camera of a rig: every
    compiled kernel of detection's downstream path has run once."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import WalkingScene
    from openmocap_studio.pipeline.runner import warm_up

    rig = SyntheticRig.around(WalkingScene(), 4, seed=2)
    rec = warm_up(rig.calibration)
    assert rec.valid.all() and (rec.used.sum(axis=1) >= 2).all()
    assert np.nanmax(rec.residual_px) < 1e-6


def _as_pgm(take_dir, out_dir):
    """A copy of a PNG take with every frame stored as PGM."""
    import shutil

    import cv2

    shutil.copytree(take_dir, out_dir)
    for png in sorted(out_dir.glob("cam*/*.png")):
        cv2.imwrite(str(png.with_suffix(".pgm")), cv2.imread(str(png), cv2.IMREAD_GRAYSCALE))
        png.unlink()
    return out_dir


def test_pgm_frames_are_read_on_the_calling_thread(
    walk4_short: SynthTakeResult, tmp_path, monkeypatch
) -> None:
    """Uncompressed frames need no decoder: no pool thread takes the GIL from the
    pipeline for them; compressed ones are decoded in the pool. Same frames, same
    result, damaged files handled alike."""
    import threading

    import openmocap_studio.pipeline.runner as runner
    from openmocap_studio.errors import DamagedFrameError
    from openmocap_studio.pipeline.timings import StageTimings

    pgm_dir = _as_pgm(walk4_short.take_dir, tmp_path / "pgm")
    threads: set[str] = set()
    read = runner.read_frame

    def recording(*args, **kwargs):
        threads.add(threading.current_thread().name)
        return read(*args, **kwargs)

    monkeypatch.setattr(runner, "read_frame", recording)
    png, pgm = read_take(walk4_short.take_dir), read_take(pgm_dir)
    frames = {}
    for take in (png, pgm):
        threads.clear()
        frames[take.path] = list(runner.iter_frame_sets(take, take.ids, StageTimings()))
        calling = threading.current_thread().name
        assert (threads == {calling}) == (take is pgm), threads
    for (i, t, a), (j, u, b) in zip(frames[png.path], frames[pgm.path], strict=True):
        assert (i, t) == (j, u)
        assert all(np.array_equal(a[c], b[c]) for c in png.ids)
    cal = read_calibration(pgm_dir / "calibration.json")
    labels = read_labels(pgm_dir / "labels.json")
    assert run_take(pgm, cal, labels).reconstructed == run_take(png, cal, labels).reconstructed
    damaged = pgm_dir / "cam2" / "000007.pgm"
    damaged.write_bytes(damaged.read_bytes()[:100])
    told: list[DamagedFrameError] = []
    summary = run_take(read_take(pgm_dir), cal, labels, on_damaged=told.append)
    assert [(e.camera_id, e.index) for e in told] == [("cam2", 7)]
    assert summary.dropped_frames == {"cam0": 0, "cam1": 0, "cam2": 1, "cam3": 0}
    with pytest.raises(DamagedFrameError, match=r"cam2/000007.pgm"):
        run_take(read_take(pgm_dir), cal, labels, strict=True)
