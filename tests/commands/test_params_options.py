"""Command-line options generated from a ``Params`` dataclass (commands/params_options.py):
flags kept by metadata, bools as --x/--no-x, values written as text, errors naming
the flag."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from openmocap_studio.commands.params_options import add_params_options, params_from_args
from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.param_fields import option


def _pair(text: str) -> tuple[int, int]:
    a, b = text.split("x")
    return int(a), int(b)


@dataclasses.dataclass(frozen=True)
class Toy:
    """A stage's parameters.

    Attributes:
        count: how many, at least 1.
        ratio: a share of 100 %.
        pair: two numbers.
        shared: one for all.
        hidden: not an option.
    """

    count: int = option(3, "Count", flag="--n", metavar="N")
    ratio: float = option(0.5, "Ratio")
    pair: tuple[int, int] = option((7, 7), "Pair", parse=_pair, text=lambda v: f"{v[0]}x{v[1]}")
    shared: bool = option(False, "Shared")
    hidden: int = 0

    def __post_init__(self) -> None:
        if self.count < 1:
            raise InputError("count must be ≥ 1", "count")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="toy")
    add_params_options(p, Toy)
    return p


def test_flags_help_and_defaults_come_from_the_class() -> None:
    text = " ".join(_parser().format_help().split())  # unwrapped
    assert "--n N" in text and "--count" not in text  # the metadata's flag
    assert "how many, at least 1. (default 3)" in text
    assert "a share of 100 %. (default 0.5)" in text  # % escaped for argparse
    assert "(default 7x7)" in text  # written as the user writes it
    assert "--shared, --no-shared" in text
    assert "--hidden" not in text


def test_only_the_given_flags_are_returned_parsed() -> None:
    p = _parser()
    assert params_from_args(p.parse_args([]), Toy) == {}
    args = p.parse_args(["--n", "5", "--pair", "9x6", "--shared", "--ratio", "0.25"])
    assert params_from_args(args, Toy) == {
        "count": 5,
        "pair": (9, 6),
        "shared": True,
        "ratio": 0.25,
    }
    assert params_from_args(p.parse_args(["--no-shared"]), Toy) == {"shared": False}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--n", "x"], "--n: 'x' is not an integer"),
        (["--n", "0"], "--n: count must be ≥ 1"),  # the class's check, named by the flag
        (["--pair", "seven"], "--pair: "),
    ],
)
def test_errors_name_the_flag(argv: list[str], message: str) -> None:
    with pytest.raises(InputError) as err:
        params_from_args(_parser().parse_args(argv), Toy)
    assert str(err.value).startswith(message)
