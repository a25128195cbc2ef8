"""Calibration files: exact round trip, optional keys, and refused bad cameras."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.calibration_file import read_calibration, write_calibration
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel


def _calibration() -> Calibration:
    cams = []
    for i, (eye, dist) in enumerate(
        [
            ((3000.0, -2500.0, 1800.0), np.array([-0.21, 0.05, 1e-4, -2e-4, 0.0])),
            ((-2800.0, -2600.0, 1700.0), np.zeros(5)),
            ((0.0, 3200.0, 2100.0), np.array([0.1, -0.02, 0.0, 0.0, 0.003])),
        ]
    ):
        cams.append(
            CameraModel.look_at(
                f"cam{i}",
                np.array(eye),
                np.array([0.0, 0.0, 900.0]),
                focal_px=812.345678901 + i,
                width=640,
                height=480,
                dist=dist,
            )
        )
    return Calibration(
        tuple(cams),
        units="mm",
        rms_reprojection_px=0.2375,
        method="wand",
        extra={
            "created": "2025-01-02T03:04:05+00:00",
            "camera_rms_reprojection_px": {"cam0": 0.21, "cam2": 0.3},
            "wand_mm": [0, 150, 500],
        },
    )


def test_round_trip_is_exact(tmp_path: Path) -> None:
    calibration = _calibration()
    path = tmp_path / "cal.json"
    write_calibration(calibration, path)
    back = read_calibration(path)
    assert back.ids == ["cam0", "cam1", "cam2"]
    assert back.units == "mm" and back.method == "wand"
    assert back.rms_reprojection_px == pytest.approx(0.2375)
    assert back.extra["created"] == "2025-01-02T03:04:05+00:00"
    assert back.extra["camera_rms_reprojection_px"] == {"cam0": 0.21, "cam2": 0.3}
    assert back.extra["wand_mm"] == [0, 150, 500]
    for a, b in zip(calibration, back, strict=True):
        assert (a.id, a.width, a.height) == (b.id, b.width, b.height)
        for name in ("K", "dist", "R", "t"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # A projection through the read-back cameras is the same to the last bit.
    points = np.array([[100.0, -50.0, 1200.0], [-300.0, 250.0, 400.0]])
    for a, b in zip(calibration, back, strict=True):
        np.testing.assert_array_equal(a.project(points), b.project(points))
    assert not list(tmp_path.glob(".*tmp")), "temporary file left behind"


def test_written_json_matches_the_spec(tmp_path: Path) -> None:
    path = tmp_path / "cal.json"
    write_calibration(_calibration(), path)
    text = path.read_text()
    doc = json.loads(text)
    assert doc["format"] == "openmocap-calibration" and doc["version"] == 1
    assert doc["units"] == "mm"
    cam = doc["cameras"][0]
    assert set(cam) >= {"id", "width", "height", "K", "dist", "R", "t"}
    assert np.shape(cam["K"]) == (3, 3) and np.shape(cam["R"]) == (3, 3)
    assert len(cam["dist"]) == 5 and len(cam["t"]) == 3
    assert cam["rms_reprojection_px"] == 0.21 and "rms_reprojection_px" not in doc["cameras"][1]
    assert text.startswith('{\n  "format"')  # indent 2
    assert '"t": [' in text and '"K": [\n' in text  # rows of numbers on one line


def test_minimal_hand_written_file(tmp_path: Path) -> None:
    path = tmp_path / "cal.json"
    path.write_text(
        json.dumps(
            {
                "format": "openmocap-calibration",
                "version": 1,
                "units": "unitless",
                "cameras": [
                    {
                        "id": "left",
                        "width": 320,
                        "height": 240,
                        "K": [[400, 0, 160], [0, 400, 120], [0, 0, 1]],
                        "dist": [0.1, -0.01],
                        "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                        "t": [0, 0, 0],
                        "serial": "ignored unknown key",
                    }
                ],
            }
        )
    )
    cal = read_calibration(path)
    assert cal.units == "unitless" and cal.rms_reprojection_px is None and cal.method is None
    np.testing.assert_array_equal(cal.camera("left").dist, [0.1, -0.01, 0, 0, 0])


def _doc() -> dict:
    return json.loads(json.dumps(_calibration_doc()))


def _calibration_doc() -> dict:
    from openmocap_studio.io.calibration_file import calibration_document

    return calibration_document(_calibration())


def _bad(**changes: object) -> dict:
    doc = copy.deepcopy(_doc())
    cam = doc["cameras"][1]
    for key, value in changes.items():
        if value is None:
            del cam[key]
        else:
            cam[key] = value
    return doc


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_bad(K=[[800, 0, 320], [0, 0, 240], [0, 0, 1]]), "camera 'cam1': K is singular"),
        (_bad(K=[[800, 0, 320], [0, 800, 240]]), r"camera 'cam1' K must have shape \(3, 3\)"),
        (_bad(K=[[800, 0, 320], [0, 800, 240], [0, 0, 2]]), "camera 'cam1': K must be upper"),
        (_bad(K="eye"), "camera 'cam1' K must"),
        (_bad(R=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]), "camera 'cam1': R is not a rotation"),
        (_bad(R=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "camera 'cam1': R is not a rotation"),
        (_bad(R=[[1, 0, 0], [0, 1, 0]]), r"camera 'cam1' R must have shape \(3, 3\)"),
        (_bad(t=[1, 2]), r"camera 'cam1' t must have shape \(3,\)"),
        (_bad(dist=[0, 0, 0, 0, 0, 0]), "camera 'cam1' dist must be a list of up to 5"),
        (_bad(dist=[0, "x"]), "camera 'cam1' dist must be numbers"),
        (_bad(width=-640), "camera 'cam1' width must be >= 1"),
        (_bad(K=None), "camera 'cam1': missing key \"K\""),
        (_bad(R=None), "camera 'cam1': missing key \"R\""),
        (_bad(t=None), "camera 'cam1': missing key \"t\""),
        (_bad(height=None), "camera 'cam1': missing key \"height\""),
        (_bad(id=None), 'camera #1: missing key "id"'),
        (_bad(id="cam0"), "camera id 'cam0' appears twice"),
        (_bad(rms_reprojection_px="low"), "camera 'cam1' rms_reprojection_px must be a finite"),
    ],
)
def test_bad_camera_is_refused_naming_file_and_camera(
    tmp_path: Path, doc: dict, message: str
) -> None:
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=message) as info:
        read_calibration(path)
    assert str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"units": "inch"}, '"units" must be one of mm, m, unitless'),
        ({"units": None}, 'missing key "units"'),
        ({"cameras": None}, 'missing key "cameras"'),
        ({"cameras": []}, '"cameras" must be a non-empty list'),
        ({"version": 2}, "unsupported version 2; this studio reads version 1"),
        ({"format": "openmocap-take"}, "\"format\" is 'openmocap-take'"),
        ({"rms_reprojection_px": "n/a"}, '"rms_reprojection_px" must be a finite number'),
        ({"method": 3}, '"method" must be a string'),
    ],
)
def test_bad_top_level_is_refused(tmp_path: Path, change: dict, message: str) -> None:
    doc = _doc()
    for key, value in change.items():
        if value is None:
            del doc[key]
        else:
            doc[key] = value
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=message) as info:
        read_calibration(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_and_garbled_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"absent.json: file not found"):
        read_calibration(tmp_path / "absent.json")
    (tmp_path / "garbled.json").write_text('{"format": "openmocap-calibration", ')
    with pytest.raises(InputError, match=r"garbled.json: not valid JSON"):
        read_calibration(tmp_path / "garbled.json")


def test_write_into_missing_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        write_calibration(_calibration(), tmp_path / "no" / "cal.json")
