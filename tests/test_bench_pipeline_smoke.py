"""scripts/bench_pipeline.py's pieces on a tiny take (20 frames, 2 cameras): the
per-stage table has its rows, the whole-pipeline table its cameras, and the plain
baseline (in-process and as ``--baseline-process``) writes a TRC of every frame.
Behaviour only: no timing is asserted."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.io.trc import read_trc

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_pipeline.py"
FRAMES = 20


def _bench():
    spec = importlib.util.spec_from_file_location("bench_pipeline_smoke", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    return _bench()


@pytest.fixture(scope="module")
def tiny_take(bench, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench_pipeline")
    return bench.render(out, 2, frames=FRAMES, image_format="pgm")


@pytest.mark.slow
def test_stage_and_rate_tables_have_their_rows(bench, tiny_take: Path) -> None:
    data = bench.load(tiny_take)
    assert len(data.frames) == FRAMES
    ours, base = bench.measure(data, 1)
    assert (ours.who, base.who) == ("ours", "baseline")
    assert ours.frames == base.frames == FRAMES
    assert ours.cameras == base.cameras == 2
    for row in (ours, base):
        assert row.total_s > 0 and row.frame_sets_per_s > 0
        assert min(row.detect_s, row.track_s, row.three_d_s) > 0
    table = bench.stage_table([("tiny", ours, base)])
    lines = table.splitlines()
    assert "load average" in lines[0]
    header = next(i for i, line in enumerate(lines) if line.startswith("take"))
    for column in ("detect", "track", "3D", "other", "total", "frame sets/s"):
        assert column in lines[header]
    rows = [line.split()[:2] for line in lines[header + 1 : header + 4]]
    assert rows == [["tiny", "ours"], ["tiny", "baseline"], ["tiny", "ours/base"]]
    assert "MocapPipeline.timings() 'reconstruct'" in table
    rates = bench.rate_table([(2, ours, base, data.decode_us)]).splitlines()
    assert "load average" in rates[0]
    assert rates[2].split()[0] == "2" and len(rates) == 3


@pytest.mark.slow
def test_baseline_in_process_finds_the_markers(bench, tiny_take: Path) -> None:
    data = bench.load(tiny_take)
    pipeline = bench.BaselinePipeline(data.calibration, data.labels)
    xyz = pipeline.process(data.frames[0], 0)
    truth = read_trc(tiny_take / "ground_truth.trc")
    index = [truth.names.index(n) for n in pipeline.names]
    seen = np.all(np.isfinite(xyz), axis=1)
    assert seen.any()
    # Frame 0 starts from the true clicks: the DLT lands on the markers.
    err = np.linalg.norm(xyz[seen] - truth.xyz[0, index][seen], axis=1)
    assert np.median(err) < 5.0


@pytest.mark.slow
def test_baseline_process_writes_every_frame(tiny_take: Path, tmp_path: Path) -> None:
    out = tmp_path / "baseline.trc"
    subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            "--baseline-process",
            str(tiny_take),
            str(tiny_take / "calibration.json"),
            str(tiny_take / "labels.json"),
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    trc = read_trc(out)
    assert trc.n_frames == FRAMES
    assert np.isfinite(trc.xyz).any()


@pytest.mark.slow
def test_end_to_end_runs_both_commands(bench, tiny_take: Path, tmp_path: Path) -> None:
    one_frame = bench.render(tmp_path, 2, frames=1, image_format="pgm")
    e2e = bench.end_to_end(tiny_take, tmp_path, repeats=1, startup_take=one_frame)
    assert e2e.ours_frames == e2e.baseline_frames == e2e.take_frames == FRAMES
    assert e2e.cameras == 2
    assert e2e.ours_startup_s is not None and e2e.baseline_startup_s is not None
    assert read_trc(tmp_path / "e2e_one_frame_baseline.trc").n_frames == 1
    text = bench.format_end_to_end(e2e)
    assert "openmocap-studio process" in text and "--baseline-process" in text
    assert "target" in text and "load average" in text
    assert "one-frame take" in text


def test_ping_pong_take_plays_forwards_then_backwards(
    bench, tiny_take: Path, tmp_path: Path
) -> None:
    long = bench.ping_pong_take(tiny_take, tmp_path / "long", laps=3)
    take, source = read_take(long), read_take(tiny_take)
    assert take.frame_count == 3 * FRAMES and take.ids == source.ids
    cam = take.ids[0]
    # lap 0 forwards, lap 1 backwards, lap 2 forwards again: no jump in the motion
    for k, i in ((0, 0), (FRAMES - 1, FRAMES - 1), (FRAMES, FRAMES - 1), (2 * FRAMES - 1, 0)):
        np.testing.assert_array_equal(read_frame(take, cam, k), read_frame(source, cam, i))
    assert (long / "labels.json").read_bytes() == (tiny_take / "labels.json").read_bytes()
