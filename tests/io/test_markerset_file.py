"""Marker-set files (spec §7): round trip, the spec's example, refused bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.markerset_file import read_marker_set, write_marker_set
from openmocap_studio.model.marker_set import DistanceStats, MarkerSet, Segment

DRONE = [[0.0, 0.0, 0.0], [120.0, 0.0, 0.0], [0.0, 80.0, 0.0], [30.0, 40.0, 60.0]]


def _set() -> MarkerSet:
    names = ("LASI", "RASI", "LPSI", "d1_a", "d1_b", "d1_c", "d1_d")
    positions = np.array(
        [[121.0, 35.2, 0.0], [-118.7, 36.0, 1.1], [np.nan] * 3, *DRONE], np.float64
    )
    return MarkerSet(
        names,
        positions,
        (
            Segment("pelvis", ("LASI", "RASI", "LPSI")),
            Segment("drone1", ("d1_a", "d1_b", "d1_c", "d1_d"), rigid=True),
        ),
        "mm",
        (DistanceStats("LASI", "RASI", 240.1, 0.8, 238.2, 242.0),),
        {"subject": {"name": "S01", "height_mm": 1780}},
    )


def _equal(a: MarkerSet, b: MarkerSet) -> None:
    assert a.names == b.names and a.segments == b.segments and a.units == b.units
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-6, equal_nan=True)
    assert a.distances == b.distances
    assert dict(a.extra) == dict(b.extra)


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "set.json"
    write_marker_set(_set(), path)
    back = read_marker_set(path)
    _equal(back, _set())
    doc = json.loads(path.read_text())
    assert doc["format"] == "openmocap-markerset" and doc["version"] == 1
    assert doc["markers"][2] == {"name": "LPSI"}  # no position: key left out
    assert doc["segments"][1] == {
        "name": "drone1",
        "markers": ["d1_a", "d1_b", "d1_c", "d1_d"],
        "rigid": True,
    }
    assert doc["distances"] == [
        {"a": "LASI", "b": "RASI", "mean": 240.1, "std": 0.8, "min": 238.2, "max": 242.0}
    ]
    assert doc["subject"] == {"name": "S01", "height_mm": 1780}  # unknown key written back
    again = tmp_path / "again.json"
    write_marker_set(back, again)
    assert again.read_text() == path.read_text()


def test_spec_example_reads(tmp_path: Path) -> None:
    path = tmp_path / "set.json"
    doc = {
        "format": "openmocap-markerset",
        "version": 1,
        "units": "mm",
        "markers": [
            {"name": "LASI", "position": [121.0, 35.2, 0.0]},
            {"name": "RASI", "position": [-118.7, 36.0, 1.1]},
            {"name": "LPSI"},
            {"name": "RPSI", "colour": "red"},
            *({"name": f"d1_{c}", "position": p} for c, p in zip("abcd", DRONE, strict=True)),
        ],
        "segments": [
            {"name": "pelvis", "markers": ["LASI", "RASI", "LPSI", "RPSI"], "rigid": False},
            {"name": "drone1", "markers": ["d1_a", "d1_b", "d1_c", "d1_d"], "rigid": True},
            {"name": "hips", "markers": ["LASI", "RASI"]},
        ],
    }
    path.write_text(json.dumps(doc))
    ms = read_marker_set(path)
    assert ms.names[:4] == ("LASI", "RASI", "LPSI", "RPSI")
    assert np.isnan(ms.positions[2]).all()
    assert [b.name for b in ms.rigid_bodies] == ["drone1"]
    assert ms.segments[2].rigid is False  # "rigid" defaults to false
    np.testing.assert_array_equal(ms.body_positions(ms.rigid_bodies[0]), DRONE)
    assert ms.distances == () and dict(ms.extra) == {}


def _doc(**changes: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "format": "openmocap-markerset",
        "version": 1,
        "units": "mm",
        "markers": [{"name": f"m{i}", "position": p} for i, p in enumerate(DRONE)],
        "segments": [{"name": "body", "markers": ["m0", "m1", "m2", "m3"], "rigid": True}],
    }
    doc.update(changes)
    return doc


def _refused(tmp_path: Path, doc: Any, match: str) -> str:
    path = tmp_path / "bad.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(InputError, match=match) as err:
        read_marker_set(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    return message


MARKERS = [{"name": f"m{i}", "position": p} for i, p in enumerate(DRONE)]


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"format": "openmocap-labels"}, "expected 'openmocap-markerset'"),
        ({"version": 2}, "unsupported version 2"),
        ({"units": 1}, '"units" must be a string'),
        ({"markers": {"m0": [0, 0, 0]}}, '"markers" must be a list'),
        ({"markers": []}, '"markers" is empty'),
        ({"markers": [*MARKERS, {"name": "m1"}]}, "marker name 'm1' is given twice"),
        ({"markers": [*MARKERS, {"position": [0, 0, 0]}]}, 'marker #4: missing key "name"'),
        ({"markers": [*MARKERS, {"name": "x", "position": [0, 0]}]}, "must be 3 numbers"),
        (
            {"markers": [*MARKERS, {"name": "x", "position": [0, "1", 0]}]},
            "marker 'x' position y must be a finite number",
        ),
        ({"segments": {}}, '"segments" must be a list'),
        ({"segments": [{"name": "s", "markers": ["m0", "zz"]}]}, "unknown marker.* zz"),
        ({"segments": [{"name": "s", "markers": ["m0"]}]}, "at least 2 markers"),
        ({"segments": [{"name": "s", "markers": ["m0", "m1", "m0"]}]}, "m0 twice"),
        ({"segments": [{"name": "s", "markers": ["m0", "m1"], "rigid": "yes"}]}, '"rigid" must'),
        (
            {
                "segments": [
                    {"name": "s", "markers": ["m0", "m1"]},
                    {"name": "s", "markers": ["m2", "m3"]},
                ]
            },
            "segment name 's' is given twice",
        ),
        ({"segments": [{"name": "s", "markers": ["m0", "m1"], "rigid": True}]}, "has 2 marker"),
        (
            {"markers": [*MARKERS[:3], {"name": "m3"}]},
            r"rigid body 'body': marker\(s\) m3 have no \"position\"",
        ),
        (
            {"markers": [{"name": f"m{i}", "position": [100.0 * i, 0, 1]} for i in range(4)]},
            "rigid body 'body': its markers are collinear",
        ),
        (
            {"distances": [{"a": "m0", "b": "m1", "mean": 1, "std": 0, "min": 1}]},
            'distance m0-m1: missing key "max"',
        ),
        (
            {"distances": [{"a": "m0", "b": "q", "mean": 1, "std": 0, "min": 1, "max": 1}]},
            "unknown marker 'q'",
        ),
        (
            {"distances": [{"a": "m0", "b": "m1", "mean": 5, "std": 0, "min": 1, "max": 2}]},
            "min <= mean <= max",
        ),
    ],
)
def test_bad_documents_are_refused(tmp_path: Path, changes: dict[str, Any], match: str) -> None:
    _refused(tmp_path, _doc(**changes), match)


def test_missing_keys_and_non_finite_numbers(tmp_path: Path) -> None:
    doc = _doc()
    del doc["units"]
    _refused(tmp_path, doc, 'missing key "units"')
    _refused(
        tmp_path,
        '{"format": "openmocap-markerset", "version": 1, "units": "mm", '
        '"markers": [{"name": "a", "position": [0, NaN, 0]}]}',
        "marker 'a' position y must be a finite number",
    )
    _refused(tmp_path, "{broken", "not valid JSON")
    with pytest.raises(InputError, match="file not found"):
        read_marker_set(tmp_path / "none.json")


def test_indistinguishable_bodies_refused_at_load(tmp_path: Path) -> None:
    markers = [*MARKERS, *({"name": f"n{i}", "position": p} for i, p in enumerate(DRONE))]
    segments = [
        {"name": "body", "markers": ["m0", "m1", "m2", "m3"], "rigid": True},
        {"name": "twin", "markers": ["n3", "n1", "n2", "n0"], "rigid": True},
    ]
    message = _refused(tmp_path, _doc(markers=markers, segments=segments), "cannot be told apart")
    assert "'body' and 'twin'" in message and "by 0.00 mm" in message


def test_write_refuses_what_read_would(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        write_marker_set(_set(), tmp_path / "no" / "set.json")
    flat = MarkerSet(("a", "b", "c"), np.zeros((3, 3)), (Segment("s", ("a", "b", "c"), True),))
    with pytest.raises(InputError, match="collinear"):
        write_marker_set(flat, tmp_path / "flat.json")
    odd = MarkerSet(("a",), np.zeros((1, 3)), extra={"x": object()})
    with pytest.raises(InputError, match="cannot write marker set"):
        write_marker_set(odd, tmp_path / "odd.json")
    assert not (tmp_path / "flat.json").exists() and not (tmp_path / "odd.json").exists()
