"""Render a scene through a synthetic rig into a take folder with its ground truth.

The folder gets the take (file-formats.md §1), ``calibration.json`` (the rig's
true calibration, §2), ``labels.json`` (frame-0 clicks at the true projections,
§3) and ``ground_truth.trc`` (the scene's 3D marker positions, Z up, mm, §4):
everything ``openmocap-studio process`` needs, and the answer to compare with.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import Scene
from openmocap_studio.cameras.synthetic import SyntheticCamera
from openmocap_studio.errors import InputError
from openmocap_studio.model.labels import InitialLabels, LabelClick

CALIBRATION_FILE = "calibration.json"
LABELS_FILE = "labels.json"
GROUND_TRUTH_FILE = "ground_truth.trc"
#: Frames rendered per task: big enough to amortise the scheduling, small enough
#: for a smooth progress report and an even load over the cores.
_CHUNK = 8


@dataclass(frozen=True)
class SynthTakeResult:
    """What :func:`render_take` wrote.

    Attributes:
        take_dir: the take folder (holds take.json and the other files).
        take_json, calibration_path, labels_path, ground_truth_path: the files.
        n_frames, n_cameras: frames per camera and cameras.
        n_images: image files written (``n_frames * n_cameras``).
        n_labels: clicks in labels.json over all cameras.
        labels: the labels written.
        elapsed_s: wall time of the rendering.
    """

    take_dir: Path
    take_json: Path
    calibration_path: Path
    labels_path: Path
    ground_truth_path: Path
    n_frames: int
    n_cameras: int
    n_images: int
    n_labels: int
    labels: InitialLabels
    elapsed_s: float


def initial_labels(
    cameras: list[SyntheticCamera], frame: int = 0, *, separation_px: float = 2.0
) -> InitialLabels:
    """Clicks at the true projections of the markers each camera sees at ``frame``.

    A marker is clicked in a camera when it is drawn there (in front, centre in
    the image) and its disk stays at least ``separation_px`` clear of every other
    drawn disk: a user does not click two names on one merged blob, and the
    tracker could not tell them apart either.
    """
    labels: dict[str, tuple[LabelClick, ...]] = {}
    for camera in cameras:
        centers, radii, visible = camera.project(frame)
        index = np.nonzero(visible)[0]
        c, r = centers[index], radii[index]
        gap = np.linalg.norm(c[:, None] - c[None], axis=2) - (r[:, None] + r[None])
        np.fill_diagonal(gap, np.inf)
        alone = np.all(gap >= separation_px, axis=1) if len(index) else np.zeros(0, bool)
        names = camera.scene.names
        labels[camera.camera_id] = tuple(
            LabelClick(names[m], float(x), float(y))
            for m, (x, y), ok in zip(index, c, alone, strict=True)
            if ok
        )
    return InitialLabels(frame=frame, cameras=labels)


def render_take(
    scene: Scene,
    rig: SyntheticRig,
    out_dir: str | PathLike[str],
    *,
    frames: int | None = None,
    noise_sigma: float = 2.0,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = False,
    reflections: int = 0,
    hot_pixels: int = 0,
    image_format: str = "png",
    workers: int | None = None,
    **camera_options: object,
) -> SynthTakeResult:
    """Render ``frames`` frames (default: all of a finite scene) of ``scene`` in every
    camera of ``rig`` into the take folder ``out_dir``, with calibration.json,
    labels.json and ground_truth.trc beside take.json.

    Cameras render and encode in a thread pool (``workers``, default one per
    core: numpy and cv2 release the GIL). ``progress(done, total)`` is called from
    the calling thread as images are written. ``overwrite`` replaces an existing
    take there (only the take's own files); otherwise a non-empty folder is an
    InputError. ``reflections`` / ``hot_pixels`` add static artefacts per camera;
    ``camera_options`` go to every SyntheticCamera (``marker_peak``,
    ``marker_radius_mm``, ``background``).
    """
    from openmocap_studio.io.calibration_file import write_calibration
    from openmocap_studio.io.labels_file import write_labels
    from openmocap_studio.io.take import TakeWriter
    from openmocap_studio.io.trc import write_trc

    out_dir = Path(out_dir)
    if frames is None:
        if scene.n_frames is None:
            raise InputError("an endless (procedural) scene needs a frame count", "--frames")
        frames = scene.n_frames
    if isinstance(frames, bool) or int(frames) != frames or frames < 1:
        raise InputError(f"frames must be a positive integer, got {frames!r}", "--frames")
    frames = int(frames)
    if scene.n_frames is not None and frames > scene.n_frames:
        raise InputError(f"{frames} frames asked, the scene has {scene.n_frames}", "--frames")
    if not math.isfinite(noise_sigma) or noise_sigma < 0:
        raise InputError(f"noise must be >= 0, got {noise_sigma}", "--noise")
    cameras = rig.cameras(
        scene,
        noise_sigma=noise_sigma,
        seed=seed,
        reflections=reflections,
        hot_pixels=hot_pixels,
        loop=False,
        **camera_options,
    )
    fps = scene.rate_hz
    start = time.perf_counter()
    writer = TakeWriter(
        out_dir,
        fps,
        [(c.camera_id, *c.resolution) for c in cameras],
        image_format=image_format,
        description=f"synthetic: {type(scene).__name__}, {len(cameras)} cameras, seed {seed}",
        source="openmocap-studio synth",
        overwrite=overwrite,
    )
    total = frames * len(cameras)

    def render_chunk(camera: SyntheticCamera, first: int) -> int:
        last = min(first + _CHUNK, frames)
        for index in range(first, last):
            writer.write(camera.camera_id, index, camera.render(index))
        return last - first

    done = 0
    try:
        n_workers = workers or os.cpu_count() or 1
        with ThreadPoolExecutor(max_workers=n_workers, thread_name_prefix="synth") as pool:
            # Frame-major order: every camera advances together, as in a recording.
            pending = {
                pool.submit(render_chunk, camera, first)
                for first in range(0, frames, _CHUNK)
                for camera in cameras
            }
            try:
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for future in finished:
                        done += future.result()
                    if progress is not None:
                        progress(done, total)
            except BaseException:
                for future in pending:
                    future.cancel()
                raise
    finally:
        writer.close()

    calibration_path = out_dir / CALIBRATION_FILE
    labels_path = out_dir / LABELS_FILE
    ground_truth_path = out_dir / GROUND_TRUTH_FILE
    write_calibration(rig.calibration, calibration_path)
    labels = initial_labels(cameras, 0)
    write_labels(labels, labels_path)
    write_trc(scene.trajectories(frames), ground_truth_path)
    return SynthTakeResult(
        take_dir=out_dir,
        take_json=out_dir / "take.json",
        calibration_path=calibration_path,
        labels_path=labels_path,
        ground_truth_path=ground_truth_path,
        n_frames=frames,
        n_cameras=len(cameras),
        n_images=done,
        n_labels=sum(len(c) for c in labels.cameras.values()),
        labels=labels,
        elapsed_s=time.perf_counter() - start,
    )
