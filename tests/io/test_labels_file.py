"""Initial-label files: round trip and refused bad entries."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.labels_file import read_labels, write_labels
from openmocap_studio.model.labels import InitialLabels, LabelClick


def _labels() -> InitialLabels:
    return InitialLabels(
        frame=12,
        cameras={
            "cam0": (LabelClick("LKNE", 312.4, 220.1), LabelClick("RKNE", 401.0, 219.7)),
            "cam1": (LabelClick("LKNE", 150.2, 230.9),),
            "cam2": (),
        },
    )


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "labels.json"
    write_labels(_labels(), path)
    back = read_labels(path)
    assert back == _labels()
    assert back.names == ["LKNE", "RKNE"]
    doc = json.loads(path.read_text())
    assert doc["format"] == "openmocap-labels" and doc["version"] == 1 and doc["frame"] == 12
    assert doc["cameras"]["cam0"][1] == {"name": "RKNE", "x": 401.0, "y": 219.7}


def test_spec_example_reads(tmp_path: Path) -> None:
    path = tmp_path / "labels.json"
    path.write_text(
        '{"format": "openmocap-labels", "version": 1, "frame": 0, "cameras": {'
        '"cam0": [{"name": "LKNE", "x": 312.4, "y": 220.1}, '
        '{"name": "RKNE", "x": 401, "y": 219.7}],'
        '"cam1": [{"name": "LKNE", "x": 150.2, "y": 230.9, "note": "ignored"}]}, "by": "me"}'
    )
    labels = read_labels(path)
    assert labels.frame == 0
    assert labels.cameras["cam0"][1] == LabelClick("RKNE", 401.0, 219.7)
    assert [c.name for c in labels.cameras["cam1"]] == ["LKNE"]


def _doc(**changes: object) -> dict:
    doc = {
        "format": "openmocap-labels",
        "version": 1,
        "frame": 0,
        "cameras": {"cam0": [{"name": "A", "x": 1.0, "y": 2.0}]},
    }
    doc.update(changes)
    return doc


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_doc(frame=-1), '"frame" must be >= 0, got -1'),
        (_doc(frame=1.5), '"frame" must be an integer'),
        (_doc(frame=True), '"frame" must be an integer'),
        (_doc(cameras=[]), '"cameras" must be an object'),
        (_doc(cameras={"cam0": {"name": "A"}}), "camera 'cam0' must hold a list"),
        (_doc(cameras={"cam0": ["A"]}), r"camera 'cam0' click #0 must be an object"),
        (
            _doc(cameras={"cam0": [{"x": 1, "y": 2}]}),
            "camera 'cam0' click #0: missing key \"name\"",
        ),
        (_doc(cameras={"cam0": [{"name": 7, "x": 1, "y": 2}]}), "name must be a non-empty string"),
        (_doc(cameras={"cam0": [{"name": "A", "x": "1", "y": 2}]}), r"\(A\) x must be a finite"),
        (_doc(cameras={"cam0": [{"name": "A", "x": 1}]}), 'missing key "y"'),
        (_doc(cameras={"cam0": [{"name": "A", "x": 1, "y": math.nan}]}), r"\(A\) y must be a fin"),
        (
            _doc(cameras={"cam0": [{"name": "A", "x": 1, "y": 2}, {"name": "A", "x": 5, "y": 6}]}),
            "camera 'cam0': name 'A' is given twice",
        ),
        (_doc(version=3), "unsupported version 3; this studio reads version 1"),
        (_doc(format="openmocap-take"), "\"format\" is 'openmocap-take'"),
    ],
)
def test_bad_labels_are_refused_naming_the_file(tmp_path: Path, doc: dict, message: str) -> None:
    path = tmp_path / "labels.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=message) as info:
        read_labels(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_and_garbled(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"none.json: file not found"):
        read_labels(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{'single': 'quotes'}")
    with pytest.raises(InputError, match=r"bad.json: not valid JSON"):
        read_labels(tmp_path / "bad.json")


def test_write_refuses_bad_labels(tmp_path: Path) -> None:
    twice = InitialLabels(0, {"cam0": (LabelClick("A", 1, 2), LabelClick("A", 3, 4))})
    with pytest.raises(InputError, match="given twice"):
        write_labels(twice, tmp_path / "a.json")
    nan = InitialLabels(0, {"cam0": (LabelClick("A", math.nan, 2),)})
    with pytest.raises(InputError, match="cannot write labels"):
        write_labels(nan, tmp_path / "b.json")
    assert not list(tmp_path.iterdir())
