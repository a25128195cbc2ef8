"""Command-line options generated from a stage's ``Params`` dataclass.

Every field whose metadata has ``"cli": True`` becomes ``--field-name`` (or the
metadata's ``"flag"``; help text from the class docstring, ``metavar`` from the
metadata, "auto" accepted where the field allows it, a bool as ``--x/--no-x``,
a tuple through the metadata's ``"parse"``: pipeline/param_fields.py); a flag not
given is left out of the overrides, so the settings file, the take's recorded
settings or the defaults decide. The DETECTOR OPTIONS of spec §6 are the
detector's fields, on every command that detects.
Light: no numpy (the parser is built for ``--help``).
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.param_fields import (
    allows_auto,
    field_docs,
    field_text,
    field_types,
    option_fields,
    parse_field,
)

DEFAULT_DETECTOR = "threshold-cc"


def cli_fields(params_cls: type) -> list[dataclasses.Field]:
    """The fields of ``params_cls`` that are command-line options, in order."""
    return option_fields(params_cls)


def flag(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


def field_flag(f: dataclasses.Field) -> str:
    """The command-line flag of field ``f``: its metadata's ``"flag"`` (an older
    name kept, e.g. ``--f``), else ``--field-name``."""
    return f.metadata.get("flag") or flag(f.name)


def _flag_of(params_cls: type, field_name: str) -> str:
    by_name = {f.name: f for f in dataclasses.fields(params_cls)}
    return field_flag(by_name[field_name]) if field_name in by_name else flag(field_name)


def add_params_options(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    params_cls: type,
    *,
    dest_prefix: str = "",
) -> None:
    """One ``--field-name`` option per command-line field of ``params_cls``."""
    docs = field_docs(params_cls)
    types = field_types(params_cls)
    for f in cli_fields(params_cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        text = docs.get(f.name, "")
        if default is not None:
            text = f"{text} (default {field_text(f, default)})".strip()
        text = text.replace("%", "%%")  # argparse formats help with %
        kwargs: dict[str, Any] = {"dest": dest_prefix + f.name, "default": None, "help": text}
        if types.get(f.name) is bool:  # --x / --no-x; None (not given) leaves the default
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            metavar = f.metadata.get("metavar", f.name.upper())
            kwargs["metavar"] = f"{{{metavar},auto}}" if allows_auto(types.get(f.name)) else metavar
        parser.add_argument(field_flag(f), **kwargs)


def params_from_args(
    args: argparse.Namespace, params_cls: type, *, dest_prefix: str = ""
) -> dict[str, Any]:
    """``{field: value}`` of the command-line fields given in ``args``, parsed by
    their types and checked by ``params_cls`` (InputError naming the flag)."""
    types = field_types(params_cls)
    given: dict[str, Any] = {}
    for f in cli_fields(params_cls):
        text = getattr(args, dest_prefix + f.name, None)
        if text is None:
            continue
        try:
            given[f.name] = parse_field(f, types.get(f.name), str(text))
        except InputError as exc:
            raise InputError(exc.problem, field_flag(f)) from None
        except ValueError as exc:
            raise InputError(str(exc), field_flag(f)) from None
    try:
        params_cls(**given)
    except InputError as exc:
        field_name = exc.source if exc.source in given else next(iter(given), exc.source)
        source = _flag_of(params_cls, field_name) if field_name else None
        raise InputError(exc.problem, source) from None
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), " ".join(_flag_of(params_cls, k) for k in given)) from None
    return given


# ------------------------------------------------------------------ the detector
def _detector_params_cls() -> type:
    from openmocap_studio.pipeline.detection.params import ThresholdCCParams

    return ThresholdCCParams


def add_detector_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The DETECTOR OPTIONS of spec §6: ``--detector NAME`` and the detector's
    command-line fields (``--threshold``, ``--min-area``, ``--max-area``)."""
    parser.add_argument(
        "--detector",
        default=None,
        metavar="NAME",
        help=f"POI detector (default {DEFAULT_DETECTOR}, or the take's recorded one)",
    )
    add_params_options(parser, _detector_params_cls())


def detector_from_args(args: argparse.Namespace) -> tuple[str | None, dict[str, Any]]:
    """``(detector name or None, {field: value})`` given on the command line."""
    return getattr(args, "detector", None), params_from_args(args, _detector_params_cls())


def detector_for_take(
    args: argparse.Namespace, take: Any
) -> tuple[str, dict[str, Any], dict[str, dict[str, Any]]]:
    """``(name, params, per-camera params)`` of the detector to run on a recorded
    ``take`` (io.take.TakeInfo): the options given, then what the take was
    recorded with (its detector.json), then "auto" (pipeline/detection/take_settings.py)."""
    import dataclasses as dc

    from openmocap_studio.io.detector_settings_file import read_detector_settings
    from openmocap_studio.pipeline.detection.take_settings import recorded_camera_params

    name, given = detector_from_args(args)
    recorded = read_detector_settings(take.path)
    if recorded is not None and name not in (None, recorded.name):
        recorded = None  # another detector: its recorded values mean nothing here
    params = dict(given)
    if recorded is not None:
        known = {f.name for f in dc.fields(_detector_params_cls())}
        params = {k: v for k, v in recorded.params.items() if k in known} | given
        name = recorded.name
    sizes = {cam.id: (cam.width, cam.height) for cam in take.cameras}
    keep_auto = {k for k, v in given.items() if v == "auto"}
    per_camera = recorded_camera_params(recorded, params, sizes, keep_auto=keep_auto)
    return name or DEFAULT_DETECTOR, params, per_camera
