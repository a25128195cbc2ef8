"""``openmocap-studio export IN -o OUT``: a trajectory file to TRC, C3D, CSV or BVH.

IN is a .trc, .c3d or .csv. For a .bvh OUT the markers are solved into a skeleton
(:mod:`openmocap_studio.pipeline.skeleton_solve`): ``--skeleton SKEL.bvh`` (markers
named after its joints, or ``--map JOINT=MARKER`` / a JSON ``{joint: marker}`` file),
or ``--bones`` with the studio's names file's bones. The forward-kinematics RMS of the
solve (mm) goes to stderr; OUT's path is the only line on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from openmocap_studio.errors import InputError

# The work (pipeline/export.py: readers, writers, the skeleton solve) is imported in
# run(), so that building the command line (--help, --version) stays light.


def parse_mapping(items: Sequence[str]) -> dict[str, str]:
    """``--map`` values: ``JOINT=MARKER`` pairs or paths of JSON ``{joint: marker}`` files."""
    mapping: dict[str, str] = {}
    for item in items:
        if "=" in item:
            joint, marker = (s.strip() for s in item.split("=", 1))
            if not joint or not marker:
                raise InputError(f"{item!r} is not JOINT=MARKER", "--map")
            mapping[joint] = marker
            continue
        try:
            data = json.loads(Path(item).read_text())
        except OSError as exc:
            raise InputError(f"cannot read ({exc.strerror or exc})", item) from None
        except json.JSONDecodeError as exc:
            raise InputError(f"not JSON ({exc.msg}, line {exc.lineno})", item) from None
        if not isinstance(data, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in data.items()
        ):
            raise InputError("must be a JSON object {joint: marker name}", item)
        mapping.update(data)
    return mapping


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "export",
        help="convert a TRC / C3D / CSV to TRC, C3D, CSV or a skeleton-solved BVH",
        description="Write IN (.trc, .c3d, .csv) as OUT (.trc, .c3d, .csv or .bvh). A BVH "
        "solves the markers into --skeleton (joints named after markers, or --map).",
    )
    p.add_argument("input", metavar="IN", help="trajectory file (.trc, .c3d, .csv)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="result file")
    p.add_argument("--skeleton", metavar="SKEL.bvh", help="BVH skeleton for a .bvh OUT")
    p.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="JOINT=MARKER|FILE.json",
        help="marker for a joint (repeatable), or a JSON {joint: marker} file",
    )
    p.add_argument("--zeros-as-missing", action="store_true", help="read (0, 0, 0) as missing")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.pipeline.export import export_take

    mapping = parse_mapping(args.map)
    if args.output.lower().endswith(".bvh") and not args.skeleton:
        raise InputError("a .bvh OUT needs --skeleton SKEL.bvh", "--skeleton")
    result = export_take(
        args.input,
        args.output,
        skeleton=args.skeleton,
        joint_markers=mapping or None,
        zeros_as_missing=args.zeros_as_missing,
    )
    print(result.summary(), file=sys.stderr)
    if result.solve is not None:
        held = int(result.solve.held.sum())
        if held:
            print(f"  {held} joint-frames held from the previous frame", file=sys.stderr)
    print(args.output)
    return 0
