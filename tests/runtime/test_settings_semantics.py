"""Settings files, names files, BVH skeletons."""

from __future__ import annotations

import json

import pytest

from openmocap_studio.cameras.scenes import WALKING_MARKERS
from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh_hierarchy import parse_bvh_hierarchy
from openmocap_studio.runtime.core import MocapCore
from openmocap_studio.runtime.semantics import default_names, default_skeleton_path
from openmocap_studio.runtime.settings import (
    StageChoice,
    StudioSettings,
    default_settings,
    default_settings_path,
    load_settings,
    save_settings,
)


def test_settings_round_trip_and_core(tmp_path) -> None:
    core = MocapCore.instance()
    core.update_params("detector", threshold=200, max_area=900.0, area_unit="px")
    core.set_stage("tracker", "kalman")
    s = core.settings()
    assert s.detector.params["threshold"] == 200 and s.tracker.name == "kalman"
    save_settings(s, tmp_path / "sub" / "settings.json")
    loaded = load_settings(tmp_path / "sub" / "settings.json")
    assert loaded == s
    MocapCore.reset_instance()
    fresh = MocapCore.instance()
    assert fresh.stage_params("detector").threshold == "auto"
    fresh.apply_settings(loaded)
    assert fresh.stage_params("detector").threshold == 200
    assert fresh.stage_params("detector").max_area == 900.0
    assert fresh.current_stage("tracker") == "kalman"


def test_defaults_unknown_keys_and_bad_files(tmp_path) -> None:
    assert default_settings() == StudioSettings()
    assert default_settings_path().name == "settings.json"
    doc = {
        "format": "openmocap-studio-settings",
        "version": 1,
        "detector": {"name": "threshold-cc", "params": {"threshold": 100, "future": 1}},
        "something_new": {"x": 1},
    }
    path = tmp_path / "s.json"
    path.write_text(json.dumps(doc))
    s = load_settings(path)
    assert s.detector == StageChoice("threshold-cc", {"threshold": 100})
    assert s.tracker.name == "alpha-beta" and s.synthetic.cameras == 4
    for bad in (
        {"detector": {"name": "nope"}},
        {"detector": {"params": {"threshold": 999}}},
        {"synthetic": {"cameras": 0}},
        {"outputs": ["xyz"]},
        {"version": 7},
    ):
        path.write_text(json.dumps({**doc, **bad}))
        with pytest.raises(InputError, match=r"s\.json"):
            load_settings(path)
    path.write_text("{not json")
    with pytest.raises(InputError, match=r"s\.json"):
        load_settings(path)


def test_names_files(tmp_path) -> None:
    assert default_names() == WALKING_MARKERS
    core = MocapCore.instance()
    assert core.names[: len(WALKING_MARKERS)] == list(WALKING_MARKERS)
    seen: list[int] = []
    core.namesChanged.connect(lambda: seen.append(1))
    f = tmp_path / "names.txt"
    f.write_text("# my marker set\nLKNE\n\n  RKNE  # right knee\nLKNE\n")
    core.load_names(f)
    assert core.names == ["LKNE", "RKNE"] and seen == [1]
    for content in (b"", b"# only a comment\n\n", b"\x00\x01\x02binary"):
        f.write_bytes(content)
        with pytest.raises(InputError, match=r"names\.txt"):
            core.load_names(f)
    with pytest.raises(InputError):
        core.load_names(tmp_path / "missing.txt")


def test_skeleton_with_and_without_motion(tmp_path) -> None:
    core = MocapCore.instance()
    core.load_skeleton(default_skeleton_path())
    assert core.names == list(WALKING_MARKERS)
    assert len(core.bones) == len(WALKING_MARKERS) - 1
    assert ("Hips", "Chest") in core.bones and ("LeftLowLeg", "LeftFoot") in core.bones
    text = default_skeleton_path().read_text()
    with_motion = text + "MOTION\nFrames: 1\nFrame Time: 0.01\n" + "0 " * 57 + "\n"
    f = tmp_path / "m.bvh"
    f.write_text(with_motion)
    core.load_skeleton(f)
    assert core.names == list(WALKING_MARKERS)
    with pytest.raises(InputError, match="closed"):
        parse_bvh_hierarchy("HIERARCHY\nROOT Hips\n{\n JOINT A\n {\n }\n")
    with pytest.raises(InputError, match="HIERARCHY"):
        parse_bvh_hierarchy("ROOT Hips { }")
    f.write_bytes(b"\x00\x00")
    with pytest.raises(InputError, match=r"m\.bvh"):
        core.load_skeleton(f)
