"""One set of DETECTOR OPTIONS on every command that detects (spec §6), generated from
the detector's Params; a take's recorded detector.json used where no option says
otherwise (issue 10, items 2 and 3)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, render_take
from openmocap_studio.cli import main
from openmocap_studio.commands.params_options import cli_fields, flag
from openmocap_studio.io.detector_settings_file import (
    RecordedDetector,
    read_detector_settings,
    write_detector_settings,
)
from openmocap_studio.io.trc import read_trc
from openmocap_studio.pipeline.detection.params import ThresholdCCParams
from openmocap_studio.pipeline.param_fields import field_docs

DETECTING = (
    ["process"],
    ["calibrate", "wand"],
    ["calibrate", "de"],
    [],  # the studio / headless capture
)


def help_of(argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        main([*argv, "--help"])
    return re.sub(r"\s+", " ", out.getvalue())


def detector_section(text: str) -> str:
    """The DETECTOR OPTIONS group of a --help, from its title to the last option's
    default."""
    start = text.index("detector options")
    end = text.index("(default auto)", text.index("--max-area", start)) + len("(default auto)")
    return text[start:end]


def test_every_detecting_command_lists_the_same_options_from_the_params() -> None:
    flags = ["--detector", *(flag(f.name) for f in cli_fields(ThresholdCCParams))]
    assert flags == ["--detector", "--threshold", "--min-area", "--max-area"]  # spec §6
    sections = {" ".join(a) or "studio": detector_section(help_of(a)) for a in DETECTING}
    first = next(iter(sections.values()))
    for name, section in sections.items():
        assert section == first, name
        for f in flags:
            assert f in section, (name, f)
    docs = field_docs(ThresholdCCParams)
    for f in cli_fields(ThresholdCCParams):
        # The help is the Params' docstring (first words), default "auto".
        assert " ".join(docs[f.name].split()[:6]) in first, f.name
        assert f.default == "auto"


def test_the_help_follows_the_params_class(monkeypatch: pytest.MonkeyPatch) -> None:
    """A field added to the Params appears on every command at once."""

    @dataclasses.dataclass(frozen=True)
    class Extended(ThresholdCCParams):
        """Parameters.

        Attributes:
            roundness: smallest blob roundness kept.
        """

        roundness: float = dataclasses.field(default=0.5, metadata={"cli": True})

    import openmocap_studio.commands.params_options as options

    monkeypatch.setattr(options, "_detector_params_cls", lambda: Extended)
    for argv in DETECTING:
        assert "--roundness" in help_of(argv), argv


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory: pytest.TempPathFactory) -> SynthTakeResult:
    scene = PendulumScene(3)
    rig = SyntheticRig.around(scene, 3, seed=1)
    return render_take(scene, rig, tmp_path_factory.mktemp("pend") / "take", frames=12)


def process(take: Path, out: Path, *extra: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(
            ["process", str(take), "--calibration", str(take / "calibration.json"),
             "--labels", str(take / "labels.json"), "-o", str(out), *extra]
        )  # fmt: skip
    return code, err.getvalue()


def test_recorded_settings_used_unless_an_option_overrides_them(
    pendulum: SynthTakeResult, tmp_path: Path
) -> None:
    take = tmp_path / "take"
    shutil.copytree(pendulum.take_dir, take)
    code, err = process(take, tmp_path / "auto.trc")
    assert code == 0 and err.count("detector cam") == 3  # chosen per camera, said
    # Recorded: a threshold no marker reaches in cam1 (its markers vanish there).
    params = dict.fromkeys(("threshold", "min_area", "max_area"), "auto")
    cams = {c: {"threshold": 128, "min_area": 2.0, "max_area": 5000.0} for c in ("cam0", "cam2")}
    cams["cam1"] = {"threshold": 255, "min_area": 4000.0, "max_area": 5000.0}
    write_detector_settings(take, RecordedDetector("threshold-cc", params, cams))
    assert read_detector_settings(take).cameras["cam1"]["threshold"] == 255
    code, err = process(take, tmp_path / "recorded.trc")
    assert code == 0 and "detector cam" not in err  # nothing left to choose
    auto, recorded = read_trc(tmp_path / "auto.trc"), read_trc(tmp_path / "recorded.trc")
    # Three cameras, one blind: the markers are still seen by two.
    assert np.isfinite(recorded.xyz).mean() == pytest.approx(np.isfinite(auto.xyz).mean())
    # An option wins over the recorded value: a min area no blob has blinds them all.
    code, _ = process(take, tmp_path / "opt.trc", "--min-area", "4000")
    assert code == 0 and not np.isfinite(read_trc(tmp_path / "opt.trc").xyz).any()
    # ... and "auto" given on the command line is chosen from the frames again.
    code, err = process(take, tmp_path / "again.trc", "--min-area", "auto")
    assert code == 0 and err.count("detector cam") == 3


def test_bad_recorded_settings_and_bad_options_name_the_file_or_flag(
    pendulum: SynthTakeResult, tmp_path: Path
) -> None:
    take = tmp_path / "take"
    shutil.copytree(pendulum.take_dir, take)
    (take / "detector.json").write_text('{"format": "openmocap-detector-settings", "version": 1}')
    code, err = process(take, tmp_path / "o.trc")
    assert code == 2 and "detector.json" in err and '"detector"' in err
    (take / "detector.json").unlink()
    bad_options = [
        (["--threshold", "bright"], "--threshold"),
        (["--max-area", "-3"], "--max-area"),
        (["--min-area", "50", "--max-area", "10"], "--min-area"),
    ]
    for bad, name in bad_options:
        code, err = process(take, tmp_path / "o.trc", *bad)
        assert code == 2 and name in err, (bad, err)
    assert not (tmp_path / "o.trc").exists()
