"""``calibrate de|wand|chessboard`` options are generated from the calibrators'
``Params`` (pipeline/calibration/params.py), and the flags the command always had
keep their names and defaults."""

from __future__ import annotations

import dataclasses

import pytest

from openmocap_studio.cli import build_parser
from openmocap_studio.commands.params_options import field_flag, params_from_args
from openmocap_studio.pipeline.calibration.params import (
    ChessboardParams,
    DEParams,
    WandFloorParams,
    WandParams,
)
from openmocap_studio.pipeline.param_fields import option_fields

KINDS = {
    "de": ((DEParams,), ["TAKE", "--labels", "L.json", "-o", "cal.json"]),
    "wand": ((WandFloorParams, WandParams), ["TAKE", "-o", "cal.json"]),
    "chessboard": ((ChessboardParams,), ["a.png", "-o", "k.json"]),
}
#: The flags of each command before they were generated (all must still work).
OLD_FLAGS = {
    "de": "--individuals --generations --f --cr --focal-min --focal-max --max-rotation",
    "wand": "--wand --lframe --floor-offset-mm",
    "chessboard": "--inner --square-mm --id",
}


def _parse(kind: str, *extra: str):
    return build_parser().parse_args(["calibrate", kind, *KINDS[kind][1], *extra])


@pytest.mark.parametrize("kind", KINDS)
def test_every_option_field_is_a_flag(kind: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["calibrate", kind, "--help"])
    text = " ".join(capsys.readouterr().out.split())  # unwrapped
    for cls in KINDS[kind][0]:
        for f in option_fields(cls):
            assert field_flag(f) in text, f.name
    for flag in OLD_FLAGS[kind].split():
        assert f" {flag} " in text, flag


@pytest.mark.parametrize("kind", KINDS)
def test_no_flag_given_means_the_params_defaults(kind: str) -> None:
    args = _parse(kind)
    for cls in KINDS[kind][0]:
        assert params_from_args(args, cls) == {}
        assert cls(**params_from_args(args, cls)) == cls()


def test_help_shows_defaults_as_written(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["calibrate", "wand", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 0,150,500)" in text and "(default 0,0,0:400,0,0:0,200,0)" in text


def test_the_old_flags_reach_the_params() -> None:
    args = _parse("de", "--individuals", "40", "--generations", "50", "--f", "0.5", "--cr",
                  "0.7", "--focal-min", "600", "--focal-max", "900", "--max-rotation", "45",
                  "--shared-focal")  # fmt: skip
    given = params_from_args(args, DEParams)
    assert dataclasses.replace(DEParams(), **given) == DEParams(
        individuals=40,
        generations=50,
        differential_variation=0.5,
        recombination=0.7,
        focal_min_px=600.0,
        focal_max_px=900.0,
        max_rotation_deg=45.0,
        shared_focal=True,
    )
    args = _parse("wand", "--wand", "0,200", "--lframe", "0,0,0:500,0,0:0,250,0",
                  "--floor-offset-mm", "7", "--min-samples-per-camera", "20")  # fmt: skip
    assert params_from_args(args, WandFloorParams) == {
        "wand_mm": (0.0, 200.0),
        "lframe_mm": ((0.0, 0.0, 0.0), (500.0, 0.0, 0.0), (0.0, 250.0, 0.0)),
        "floor_offset_mm": 7.0,
    }
    assert params_from_args(args, WandParams) == {"min_samples_per_camera": 20}
    args = _parse("chessboard", "--inner", "9x6", "--square-mm", "30", "--id", "cam2")
    assert ChessboardParams(**params_from_args(args, ChessboardParams)) == ChessboardParams(
        (9, 6), 30.0, "cam2"
    )
