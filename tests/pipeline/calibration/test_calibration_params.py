"""The calibrators' parameters (pipeline/calibration/params.py): one light source of
names, defaults and checks for the command line and the calibration dialog."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from openmocap_studio.cameras.scenes import WAND_SPACING_MM
from openmocap_studio.pipeline.calibration import chessboard, de, wand
from openmocap_studio.pipeline.calibration.base import CalibrationError
from openmocap_studio.pipeline.calibration.ground_plane import LFRAME_MM
from openmocap_studio.pipeline.calibration.params import (
    ChessboardParams,
    DEParams,
    WandFloorParams,
    WandParams,
    inner_text,
    mm_list_text,
    parse_inner,
    parse_mm_list,
    parse_points,
    points_text,
)
from openmocap_studio.pipeline.param_fields import field_docs, field_types, option_fields


def test_defaults_are_the_originals_and_the_spec() -> None:
    p = DEParams()
    assert (p.individuals, p.generations) == (30, 1000)
    assert (p.differential_variation, p.recombination) == (0.84, 0.9)
    assert (p.focal_min_px, p.focal_max_px, p.max_rotation_deg) == (500.0, 1500.0, 90.0)
    assert ChessboardParams() == ChessboardParams((7, 7), 22.0, "cam0")
    floor = WandFloorParams()
    assert floor.wand_mm == WAND_SPACING_MM == (0.0, 150.0, 500.0)
    assert np.array_equal(np.array(floor.lframe_mm), LFRAME_MM) and floor.floor_offset_mm == 0.0
    assert WandParams().min_samples_per_camera == 30


def test_the_calibrators_modules_re_export_them() -> None:
    assert de.DEParams is DEParams and de.DECalibrator.Params is DEParams
    assert wand.WandParams is WandParams and wand.WandCalibrator.Params is WandParams
    assert chessboard.ChessboardParams is ChessboardParams
    assert chessboard.parse_inner is parse_inner


@pytest.mark.parametrize("cls", [DEParams, WandParams, ChessboardParams, WandFloorParams])
def test_every_option_has_a_label_and_help(cls: type) -> None:
    docs = field_docs(cls)
    for f in option_fields(cls):
        assert f.metadata["label"], f.name
        assert docs.get(f.name), f.name  # the "Attributes:" entry is the help text


@pytest.mark.parametrize(
    ("make", "field", "message"),
    [
        (lambda: DEParams(individuals=3), "individuals", "≥ 5"),
        (lambda: DEParams(individuals=7.5), "individuals", "must be an integer"),
        (lambda: DEParams(focal_min_px=900.0, focal_max_px=800.0), "focal_min_px", "focal bounds"),
        (lambda: DEParams(recombination=float("nan")), "recombination", "must be a number"),
        (lambda: WandParams(min_coverage=1.5), "min_coverage", "0..1"),
        (lambda: ChessboardParams(inner=(1, 7)), "inner", "7x7"),
        (lambda: ChessboardParams(square_mm=0.0), "square_mm", "positive"),
        (lambda: WandFloorParams(wand_mm=(500.0, 0.0)), "wand_mm", "increasing"),
        (lambda: WandFloorParams(lframe_mm=((0, 0, 0), (1, 0, 0))), "lframe_mm", "≥ 3 points"),
    ],
)
def test_a_bad_value_names_its_field(make, field: str, message: str) -> None:
    with pytest.raises(CalibrationError, match=message) as err:
        make()
    assert err.value.source == field  # the CLI turns it into the flag, the dialog the label


def test_values_are_stored_as_plain_numbers() -> None:
    p = DEParams(individuals=np.int64(40), focal_min_px=np.int32(600))
    assert type(p.individuals) is int and type(p.focal_min_px) is float
    floor = WandFloorParams(wand_mm=np.array([0, 200]), lframe_mm=[[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert floor.wand_mm == (0.0, 200.0) and floor.lframe_mm[1] == (1.0, 0.0, 0.0)


def test_text_round_trips() -> None:
    assert parse_inner(inner_text((9, 6))) == (9, 6) and inner_text((7, 7)) == "7x7"
    assert mm_list_text(WandFloorParams().wand_mm) == "0,150,500"
    assert parse_mm_list("0, 150,500") == (0.0, 150.0, 500.0)
    assert points_text(WandFloorParams().lframe_mm) == "0,0,0:400,0,0:0,200,0"
    assert parse_points("0,0,0:400,0,0:0,200,0") == WandFloorParams().lframe_mm
    for parse, bad in ((parse_mm_list, "0,abc"), (parse_points, "0,0:x")):
        with pytest.raises(ValueError, match="in mm"):
            parse(bad)
    with pytest.raises(CalibrationError, match="--inner: inner corners must be like 7x7"):
        parse_inner("seven")


def test_field_types_resolve_beside_a_type_only_import() -> None:
    """WandParams.intrinsics names Calibration, imported for type checking only: the
    other fields' types still resolve (the command line parses by them)."""
    types = field_types(WandParams)
    assert types["min_samples_per_camera"] is int and types["max_rms_px"] is float


SCRIPT = """
import sys
import openmocap_studio.pipeline.calibration.params
import openmocap_studio.pipeline.calibration as calibration
light = not {"numpy", "scipy", "cv2"} & {m.split(".")[0] for m in sys.modules}
from openmocap_studio.pipeline.calibration.base import CALIBRATORS
print(light, ",".join(CALIBRATORS.names), calibration.DECalibrator.name)
"""


def test_the_parameters_are_light_and_the_registry_loads_every_calibrator() -> None:
    """Importing the parameters (and the package) imports no numpy; the registry,
    reached through any module, still knows every calibrator."""
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=60
    ).stdout.split()
    assert out[0] == "True"
    assert sorted(out[1].split(",")) == ["chessboard", "differential-evolution", "wand"]
    assert out[2] == "differential-evolution"
