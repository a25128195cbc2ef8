"""The layers import downwards only: model ← io ← pipeline ← runtime ← gui.

model and io are the file formats and the data: an outside tool can use them
without the algorithms, so neither imports pipeline, runtime, cameras or gui
(at module level or inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import openmocap_studio

ROOT = Path(openmocap_studio.__file__).parent
ABOVE = {
    "model": ("io", "pipeline", "runtime", "cameras", "gui", "commands"),
    "io": ("pipeline", "runtime", "cameras", "gui", "commands"),
}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


@pytest.mark.parametrize("layer", sorted(ABOVE))
def test_a_layer_imports_nothing_above_it(layer: str) -> None:
    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] == "openmocap_studio" and len(parts) > 1 and parts[1] in ABOVE[layer]:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "\n".join(bad)
