"""Offline ``process`` with labels at any frame (file-formats.md §3): the take is
tracked backwards and forwards from the labels' frame and every frame is filled."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import Scene, TrajectoryScene, WalkingScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, initial_labels, render_take
from openmocap_studio.errors import DamagedFrameError
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.take import read_take
from openmocap_studio.io.trc import TrcWriter, read_trc
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline import runner
from openmocap_studio.pipeline.evaluation import AccuracyReport, compare
from openmocap_studio.pipeline.runner import (
    FrameSetResult,
    PipelineSettings,
    RunSummary,
    run_take,
    session_names,
)

FRAMES = 80  # the procedural walk at 100 Hz: 0.8 s, about 2/3 of a stride
MIDDLE = FRAMES // 2
REAL_WALK = Path(__file__).resolve().parents[3] / "shared/data/trajectories"
REAL_WALK_TRC = REAL_WALK / "opensim_gait2354_subject01_walk1.trc"


@dataclass
class Run:
    """One run_take over a take: its summary, its TRC and what the callbacks got."""

    summary: RunSummary
    trc_path: Path
    trc: MarkerTrajectories
    frames: list[FrameSetResult]
    progress: list[tuple[int, int]]


@dataclass
class Take:
    rendered: SynthTakeResult
    scene: Scene
    rig: SyntheticRig
    calibration: Calibration
    truth: MarkerTrajectories

    def labels(self, frame: int) -> InitialLabels:
        """The clicks a user would make at ``frame`` (true projections, clear blobs)."""
        cameras = self.rig.cameras(self.scene, noise_sigma=2.0, seed=0, loop=False)
        return initial_labels(cameras, frame)


def render(out: Path, scene: Scene, n_cameras: int, frames: int, seed: int) -> Take:
    rig = SyntheticRig.around(scene, n_cameras, seed=seed)
    rendered = render_take(scene, rig, out, frames=frames, noise_sigma=2.0, seed=0)
    return Take(
        rendered,
        scene,
        rig,
        read_calibration(rendered.calibration_path),
        read_trc(rendered.ground_truth_path),
    )


def process(
    take_dir: Path,
    calibration: Calibration,
    labels: InitialLabels,
    out: Path,
    settings: PipelineSettings | None = None,
    **options: object,
) -> Run:
    info = read_take(take_dir)
    frames: list[FrameSetResult] = []
    progress: list[tuple[int, int]] = []
    writer = TrcWriter()
    writer.open(out, session_names(labels), info.fps, calibration.units)
    try:
        summary = run_take(
            info,
            calibration,
            labels,
            [writer],
            settings,
            on_frame=frames.append,
            progress=lambda done, total: progress.append((done, total)),
            **options,  # type: ignore[arg-type]
        )
    finally:
        writer.close()
    return Run(summary, out, read_trc(out), frames, progress)


def rows(trc_path: Path) -> tuple[list[int], list[float]]:
    """The ``Frame#`` and ``Time`` cells of every data row of a TRC file."""
    lines = trc_path.read_text().splitlines()[5:]
    cells = [line.split("\t") for line in lines if line.strip()]
    return [int(c[0]) for c in cells], [float(c[1]) for c in cells]


def select(
    t: MarkerTrajectories, names: list[str], frames: slice = slice(None)
) -> MarkerTrajectories:
    """Those markers (in that order) over those frames."""
    xyz = t.xyz[frames][:, [t.names.index(n) for n in names]]
    return MarkerTrajectories(list(names), xyz, t.rate_hz, t.units)


def accuracy(
    run: Run, take: Take, names: list[str] | None = None, frames: slice = slice(None)
) -> AccuracyReport:
    """compare() against the truth over ``frames``, of the markers ``names`` (default:
    every marker the run named)."""
    result = select(run.trc, names or run.trc.names, frames)
    return compare(result, select(take.truth, take.truth.names, frames), take.calibration)


# ---------------------------------------------------------------- the procedural walk
@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Take:
    """The procedural walker through 4 cameras, 80 frames."""
    return render(tmp_path_factory.mktemp("both") / "take", WalkingScene(), 4, FRAMES, seed=0)


@pytest.fixture(scope="module")
def from_start(walk: Take, tmp_path_factory: pytest.TempPathFactory) -> Run:
    out = tmp_path_factory.mktemp("start") / "out.trc"
    return process(walk.rendered.take_dir, walk.calibration, walk.labels(0), out)


@pytest.fixture(scope="module")
def from_middle(walk: Take, tmp_path_factory: pytest.TempPathFactory) -> Run:
    out = tmp_path_factory.mktemp("middle") / "out.trc"
    return process(walk.rendered.take_dir, walk.calibration, walk.labels(MIDDLE), out)


def test_labels_mid_take_fill_the_frames_before_them(
    walk: Take, from_start: Run, from_middle: Run
) -> None:
    start, middle = accuracy(from_start, walk), accuracy(from_middle, walk)
    # Measured: both RMS 0.12 mm, max 1.0 mm, 0 gross, coverage 100 % (1440 marker-frames).
    assert middle.gross == 0, middle.summary()
    assert middle.rms_mm <= 1.25 * start.rms_mm, (middle.summary(), start.summary())
    assert middle.coverage >= 0.99 * start.coverage, (middle.summary(), start.summary())
    before = accuracy(from_middle, walk, frames=slice(0, MIDDLE))
    after = accuracy(from_middle, walk, frames=slice(MIDDLE, None))
    assert before.visible_2plus > 0 and after.visible_2plus > 0
    assert before.coverage >= 0.99 and after.coverage >= 0.99, (before.summary(), after.summary())
    assert before.gross == after.gross == 0


def test_frames_are_written_once_in_take_order_with_their_real_numbers(
    walk: Take, from_middle: Run
) -> None:
    numbers, times = rows(from_middle.trc_path)
    assert numbers == list(range(1, FRAMES + 1))  # TRC frame numbers start at 1
    assert np.allclose(times, np.arange(FRAMES) / 100.0, atol=1e-6)
    # on_frame: each frame once, as processed (the backward pass first), real index/time.
    got = [(r.index, r.time_s) for r in from_middle.frames]
    order = [*range(MIDDLE - 1, -1, -1), *range(MIDDLE, FRAMES)]
    assert [i for i, _ in got] == order
    assert np.allclose([t for _, t in got], np.array(order) / 100.0)
    for result in from_middle.frames:
        assert result.reconstruction.index == result.index
        assert result.reconstruction.time_s == result.time_s
        assert {c.index for c in result.cameras.values()} == {result.index}
    # The TRC holds what was reconstructed, frame by frame (to its printed precision).
    by_index = {r.index: r.reconstruction for r in from_middle.frames}
    for f in range(FRAMES):
        assert np.allclose(from_middle.trc.xyz[f], by_index[f].xyz, atol=1e-4, equal_nan=True), f


def test_summary_and_progress_count_each_frame_once(walk: Take, from_middle: Run) -> None:
    s = from_middle.summary
    names = list(session_names(walk.labels(MIDDLE)))
    assert s.frames == FRAMES and list(s.names) == names == from_middle.trc.names
    assert s.marker_frames == FRAMES * len(names)
    assert s.reconstructed == int(np.isfinite(from_middle.trc.xyz).all(axis=2).sum())
    assert set(s.dropped_frames.values()) == {0} and s.damaged_total == 0
    # Frame MIDDLE is detected twice (each pass starts there with the clicks).
    assert s.timings.count["detect"] == (FRAMES + 1) * 4
    assert from_middle.progress == [(i, FRAMES) for i in range(1, FRAMES + 1)]


def test_labels_at_frame_0_take_the_forward_path_only(
    walk: Take, from_start: Run, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Labels at frame 0 run exactly what run_take ran before both directions (the
    forward pass over frames 0 … F-1): the same TRC, byte for byte."""

    def no_backward_pass(*args: object) -> list[Reconstruction]:
        raise AssertionError("labels at frame 0 need no backward pass")

    monkeypatch.setattr(runner, "_backward_pass", no_backward_pass)
    out = tmp_path / from_start.trc_path.name
    again = process(walk.rendered.take_dir, walk.calibration, walk.labels(0), out)
    assert out.read_bytes() == from_start.trc_path.read_bytes()
    assert [r.index for r in again.frames] == list(range(FRAMES))
    assert again.summary.timings.count["detect"] == FRAMES * 4


def test_backward_pass_is_the_forward_pass_of_the_reversed_take(walk: Take, tmp_path: Path) -> None:
    """Tracking backwards from frame L is tracking the time-reversed take forwards from
    its frame F-1-L: mirrored indices and times, mapped back, give the same numbers."""
    source = walk.rendered.take_dir
    reversed_dir = tmp_path / "reversed"
    reversed_dir.mkdir()
    for name in ("take.json", "calibration.json"):
        shutil.copy(source / name, reversed_dir / name)
    info = read_take(source)
    for cam in info.cameras:
        (reversed_dir / cam.folder).mkdir()
        for i in range(FRAMES):
            shutil.copy(
                source / cam.folder / f"{i:06d}.png",
                reversed_dir / cam.folder / f"{FRAMES - 1 - i:06d}.png",
            )
    # Fixed detector settings: "auto" samples other frames of a reversed take.
    fixed = PipelineSettings(detector_params={"threshold": 128, "min_area": 3, "max_area": 2000})
    labels = walk.labels(MIDDLE)
    mirrored = InitialLabels(FRAMES - 1 - MIDDLE, labels.cameras)
    ahead = process(source, walk.calibration, labels, tmp_path / "a.trc", fixed)
    back = process(reversed_dir, walk.calibration, mirrored, tmp_path / "b.trc", fixed)
    assert ahead.summary.reconstructed > 0.95 * ahead.summary.marker_frames
    assert np.array_equal(ahead.trc.xyz, back.trc.xyz[::-1], equal_nan=True)


def test_damaged_and_dropped_frames_are_counted_once(walk: Take, tmp_path: Path) -> None:
    take_dir = tmp_path / "take"
    shutil.copytree(walk.rendered.take_dir, take_dir)
    (take_dir / "cam0" / f"{MIDDLE:06d}.png").unlink()  # missing at the labels' frame
    damaged = [take_dir / "cam2" / f"{MIDDLE + 2:06d}.png", take_dir / "cam1" / "000007.png"]
    damaged.append(take_dir / "cam3" / f"{MIDDLE:06d}.png")  # read by both passes
    for path in damaged:
        path.write_bytes(path.read_bytes()[:100])
    told: list[DamagedFrameError] = []
    run = process(
        take_dir,
        walk.calibration,
        walk.labels(MIDDLE),
        tmp_path / "out.trc",
        on_damaged=told.append,
    )
    s = run.summary
    # Told once each, as met: the backward pass's first (frame 7), then the forward's.
    assert [(e.camera_id, e.index) for e in told] == [
        ("cam1", 7),
        ("cam3", MIDDLE),
        ("cam2", MIDDLE + 2),
    ]
    assert s.damaged_frames == {"cam0": 0, "cam1": 1, "cam2": 1, "cam3": 1}
    assert s.damaged_paths == [damaged[1], damaged[2], damaged[0]]  # in frame order
    assert s.dropped_frames == {"cam0": 1, "cam1": 1, "cam2": 1, "cam3": 1}
    assert s.frames == FRAMES and s.marker_frames == FRAMES * len(run.trc.names)
    report = accuracy(run, walk)
    assert report.gross == 0 and report.coverage >= 0.99, report.summary()


# ------------------------------------------------------------------ the real walk
@pytest.fixture(scope="module")
def real_walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[Take, Run, Run]:
    """The first 100 frames of the OpenSim walk (41 markers, 60 Hz) through 4 cameras,
    processed with labels at frame 0 and at frame 50."""
    if not REAL_WALK_TRC.is_file():
        pytest.skip(f"{REAL_WALK_TRC} is not here")
    folder = tmp_path_factory.mktemp("real")
    take = render(folder / "take", TrajectoryScene.from_file(REAL_WALK_TRC), 4, 100, seed=0)
    runs = [
        process(take.rendered.take_dir, take.calibration, take.labels(f), folder / f"L{f}.trc")
        for f in (0, 50)
    ]
    return take, runs[0], runs[1]


def test_real_walk_labelled_mid_take_tracks_backwards_as_well_as_forwards(
    real_walk: tuple[Take, Run, Run],
) -> None:
    """What both directions are responsible for, on the markers both frame 0's and
    frame 50's clicks name (each frame's own clicks name a few others: see below)."""
    take, start, middle = real_walk
    common = [n for n in start.trc.names if n in middle.trc.names]
    assert len(common) >= 35
    whole = accuracy(middle, take, common)
    before = accuracy(middle, take, common, slice(0, 50))
    after = accuracy(middle, take, common, slice(50, None))
    forward_only = accuracy(start, take, common)
    # Measured: RMS 0.28 mm, 0 gross; coverage 100 % before frame 50, 99.9 % from it;
    # labelled at frame 0: 99.8 %, 0 gross.
    assert whole.gross == 0, whole.summary()
    assert whole.rms_mm <= 1.0, whole.summary()
    assert before.coverage >= 0.99 * after.coverage, (before.summary(), after.summary())
    assert whole.coverage >= 0.95 * forward_only.coverage, (
        whole.summary(),
        forward_only.summary(),
    )
    numbers, _ = rows(middle.trc_path)
    assert numbers == list(range(1, 101))


@pytest.mark.xfail(
    strict=True,
    reason="measured (4 cameras, rig seed 0): 0 marker-frames > 30 mm, coverage 98.64 % of "
    "the marker-frames seen by >= 2 cameras. Frame 50's clicks name L.Toe.Med and "
    "L.Toe.Tip, which touch or merge in every camera over frames 26-49 (frame 0's do not "
    "name them: merged there); a toe placed again off what the clicks taught is dropped "
    "(it was once placed 37 mm off, between the two), and the search that follows does not "
    "name it again. Labelled at frame 0: 99.85 %, 0 gross.",
)
def test_real_walk_labelled_mid_take_meets_the_target(
    real_walk: tuple[Take, Run, Run],
) -> None:
    """The target of issue 11 item 6: labels at the middle frame, coverage >= 99 % of
    the marker-frames seen by >= 2 cameras over the whole take, none off by > 30 mm."""
    take, _, middle = real_walk
    report = accuracy(middle, take)
    assert report.gross == 0 and report.coverage >= 0.99, report.summary()
