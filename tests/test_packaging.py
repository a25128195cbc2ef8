"""What an installed studio needs: every package listed in pyproject, resources found."""

from __future__ import annotations

import importlib.resources
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject() -> None:
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    src = ROOT / "src"
    found = {
        ".".join(p.parent.relative_to(src).parts)
        for p in (src / "openmocap_studio").rglob("__init__.py")
    }
    assert listed == found | {"openmocap_studio.resources"}


def test_resources_ship_with_the_package() -> None:
    files = importlib.resources.files("openmocap_studio.resources")
    names = [n for n in files.joinpath("default_names.txt").read_text().splitlines() if n.strip()]
    assert "Hips" in names
    assert files.joinpath("default_skeleton.bvh").read_text().startswith("HIERARCHY")
    assert files.joinpath("default_settings.json").is_file()
    assert any(p.name.endswith(".svg") for p in files.joinpath("icons").iterdir())
