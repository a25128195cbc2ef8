"""Studio settings: which algorithm runs each stage with which parameters, the
synthetic rig, the output formats. A versioned JSON document::

    {"format": "openmocap-studio-settings", "version": 1,
     "detector": {"name": "threshold-cc", "params": {"threshold": 230, ...}},
     "tracker": {...}, "reconstructor": {...},
     "synthetic": {"cameras": 4, "scene": "walking", "fps": 100},
     "outputs": ["trc"], "feedback": true}

Missing keys take the defaults (resources/default_settings.json), unknown keys
(also unknown stage parameters) are ignored, and a bad value is an InputError
naming the file. Non-finite parameter values are written as the strings
"inf", "-inf", "nan" (JSON has no infinity).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.io.json_file import read_json_document, write_json_document
from openmocap_studio.pipeline.runner import PipelineSettings, _load_implementations
from openmocap_studio.runtime.semantics import resource_path

SETTINGS_FORMAT = "openmocap-studio-settings"
SETTINGS_VERSION = 1
DEFAULT_SETTINGS_FILE = "default_settings.json"
STAGES = ("detector", "tracker", "reconstructor", "capture")


@dataclass(frozen=True)
class StageChoice:
    """One stage: its registry name and parameter overrides (field → value)."""

    name: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SyntheticSettings:
    """The demo rig: ``cameras`` synthetic cameras filming ``scene`` at ``fps`` Hz."""

    cameras: int = 4
    scene: str = "walking"
    fps: float = 100.0


@dataclass(frozen=True)
class StudioSettings:
    detector: StageChoice = StageChoice("threshold-cc")
    tracker: StageChoice = StageChoice("alpha-beta")
    reconstructor: StageChoice = StageChoice("linear-eigen")
    capture: StageChoice = StageChoice("3d-feedback")
    synthetic: SyntheticSettings = SyntheticSettings()
    outputs: tuple[str, ...] = ("trc",)
    feedback: bool = True

    def stage(self, stage: str) -> StageChoice:
        if stage not in STAGES:
            raise InputError(f"unknown stage {stage!r} (choose from {', '.join(STAGES)})")
        return getattr(self, stage)

    def pipeline_settings(self) -> PipelineSettings:
        """The pure pipeline's settings for these choices."""
        return PipelineSettings(
            detector=self.detector.name,
            tracker=self.tracker.name,
            reconstructor=self.reconstructor.name,
            detector_params=dict(self.detector.params),
            tracker_params=dict(self.tracker.params),
            reconstructor_params=dict(self.reconstructor.params),
            capture=self.capture.name,
            capture_params=dict(self.capture.params),
            feedback=self.feedback,
        )

    def to_document(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"format": SETTINGS_FORMAT, "version": SETTINGS_VERSION}
        for stage in STAGES:
            choice = self.stage(stage)
            doc[stage] = {
                "name": choice.name,
                "params": {k: _encode(v) for k, v in choice.params.items()},
            }
        doc["synthetic"] = dataclasses.asdict(self.synthetic)
        doc["outputs"] = list(self.outputs)
        doc["feedback"] = self.feedback
        return doc


def _encode(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, tuple):
        return [_encode(v) for v in value]
    return value


def _decode(value: Any, default: Any) -> Any:
    """JSON value → the type of the parameter's default (strings for infinities,
    lists for tuples)."""
    if isinstance(default, float) and value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, tuple) and isinstance(value, list):
        return tuple(value)
    return value


def stage_registry(stage: str) -> Any:
    """The registry of ``stage`` ("detector" | "tracker" | "reconstructor" | "capture")."""
    _load_implementations()
    from openmocap_studio.pipeline.capture import CAPTURE_STAGES
    from openmocap_studio.pipeline.detection import DETECTORS
    from openmocap_studio.pipeline.reconstruction import RECONSTRUCTORS
    from openmocap_studio.pipeline.tracking import TRACKERS

    registries = {
        "detector": DETECTORS,
        "tracker": TRACKERS,
        "reconstructor": RECONSTRUCTORS,
        "capture": CAPTURE_STAGES,
    }
    if stage not in registries:
        raise InputError(f"unknown stage {stage!r} (choose from {', '.join(STAGES)})")
    return registries[stage]


def params_dict(params: Any) -> dict[str, Any]:
    """A stage's frozen Params dataclass → ``{field: value}``."""
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}


def _stage_from_doc(stage: str, raw: Any, default: StageChoice, source: Path) -> StageChoice:
    if raw is None:
        return default
    if not isinstance(raw, dict):
        raise InputError(f'"{stage}" must be an object {{"name": ..., "params": {{...}}}}', source)
    name = raw.get("name", default.name)
    if not isinstance(name, str):
        raise InputError(f'"{stage}" name must be a string, got {name!r}', source)
    registry = stage_registry(stage)
    if name not in registry:
        raise InputError(
            f"unknown {stage} {name!r} (choose from {', '.join(registry.names)})", source
        )
    raw_params = raw.get("params", {})
    if not isinstance(raw_params, dict):
        raise InputError(f'"{stage}" params must be an object, got {raw_params!r}', source)
    cls = registry.get(name)
    base = cls.Params()
    defaults = params_dict(base)
    params = {k: _decode(v, defaults[k]) for k, v in raw_params.items() if k in defaults}
    try:
        dataclasses.replace(base, **params)  # validates (Params.__post_init__)
    except (InputError, TypeError, ValueError) as exc:
        problem = exc.problem if isinstance(exc, InputError) else str(exc)
        raise InputError(f"{stage} {name!r} parameters: {problem}", source) from None
    return StageChoice(name, params)


def settings_from_document(doc: Mapping[str, Any], source: str | PathLike[str]) -> StudioSettings:
    """Validate a settings document (see the module docstring) against ``base``
    defaults; InputError naming ``source``."""
    source = Path(source)
    base = StudioSettings()
    stages = {s: _stage_from_doc(s, doc.get(s), base.stage(s), source) for s in STAGES}
    synth = doc.get("synthetic", {})
    if not isinstance(synth, dict):
        raise InputError('"synthetic" must be an object', source)
    cameras = synth.get("cameras", base.synthetic.cameras)
    if isinstance(cameras, bool) or not isinstance(cameras, int) or cameras < 1:
        raise InputError(f'"synthetic" cameras must be an integer >= 1, got {cameras!r}', source)
    scene = synth.get("scene", base.synthetic.scene)
    if not isinstance(scene, str) or not scene.strip():
        raise InputError(f'"synthetic" scene must be a name, got {scene!r}', source)
    fps = synth.get("fps", base.synthetic.fps)
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
        raise InputError(f'"synthetic" fps must be a positive number, got {fps!r}', source)
    outputs = doc.get("outputs", list(base.outputs))
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise InputError('"outputs" must be a list of format names ("trc", "csv")', source)
    from openmocap_studio.io.output_writer import WRITERS
    from openmocap_studio.io.writers import _load_writers

    _load_writers()
    unknown = [o for o in outputs if o not in WRITERS]
    if unknown:
        raise InputError(
            f'"outputs" has unknown format(s) {", ".join(unknown)} '
            f"(choose from {', '.join(WRITERS.names)})",
            source,
        )
    feedback = doc.get("feedback", base.feedback)
    if not isinstance(feedback, bool):
        raise InputError(f'"feedback" must be true or false, got {feedback!r}', source)
    return StudioSettings(
        **stages,
        synthetic=SyntheticSettings(int(cameras), scene.strip(), float(fps)),
        outputs=tuple(dict.fromkeys(outputs)),
        feedback=feedback,
    )


def load_settings(path: str | PathLike[str]) -> StudioSettings:
    """Read a settings file; InputError naming it when it is not a valid one."""
    doc = read_json_document(path, SETTINGS_FORMAT, SETTINGS_VERSION)
    return settings_from_document(doc, path)


def save_settings(settings: StudioSettings, path: str | PathLike[str]) -> None:
    """Write ``settings`` atomically (creating the folder)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_document(path, settings.to_document())
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror or exc})", path) from None


def default_settings() -> StudioSettings:
    """The shipped defaults (resources/default_settings.json)."""
    return load_settings(resource_path(DEFAULT_SETTINGS_FILE))


def default_settings_path() -> Path:
    """Where the user's settings live: the platform's config folder
    (``$XDG_CONFIG_HOME`` or ~/.config on Linux, ~/Library/Application Support on
    macOS, %APPDATA% on Windows) / openmocap-studio / settings.json."""
    if sys.platform.startswith("win"):
        root = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    elif sys.platform == "darwin":
        root = Path.home() / "Library" / "Application Support"
    else:
        root = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return root / "openmocap-studio" / "settings.json"
