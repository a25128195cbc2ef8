"""The stage registries: names, errors, and implementations loaded on first lookup."""

from __future__ import annotations

import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.registry import Registry


def test_load_runs_once_on_the_first_lookup() -> None:
    calls: list[int] = []

    def load() -> None:
        calls.append(1)
        registry.register("a")(type("A", (), {}))

    registry: Registry[object] = Registry("thing", load=load)
    assert calls == []  # creating (importing) the registry loads nothing
    assert registry.names == ["a"] and calls == [1]
    assert "a" in registry and registry.get("a").name == "a" and list(registry) == ["a"]
    assert calls == [1]
    with pytest.raises(InputError, match=r"--thing: unknown thing 'b' \(choose from a\)"):
        registry.get("b")


def test_a_failed_load_is_tried_again() -> None:
    attempts: list[int] = []

    def load() -> None:
        attempts.append(1)
        if len(attempts) == 1:
            raise ImportError("not yet")

    registry: Registry[object] = Registry("thing", load=load)
    with pytest.raises(ImportError):
        registry.names  # noqa: B018
    assert registry.names == [] and len(attempts) == 2
