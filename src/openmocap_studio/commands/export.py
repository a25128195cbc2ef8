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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

from openmocap_studio.commands.clean import read_trajectories, write_trajectories
from openmocap_studio.errors import InputError

# The BVH reader / writer, the writers and the solve are imported where used, so that
# building the command line (--help, --version) stays light.
if TYPE_CHECKING:
    from openmocap_studio.io.bvh import BvhFile
    from openmocap_studio.pipeline.skeleton_solve import SkeletonSolve

EXPORT_TYPES = (".trc", ".c3d", ".csv", ".bvh")


@dataclass
class ExportResult:
    """What :func:`export_take` wrote: ``frames`` and, for BVH, the ``solve``."""

    path: Path
    frames: int
    solve: SkeletonSolve | None = None

    def summary(self) -> str:
        text = f"{self.path.name}: {self.frames} frames"
        if self.solve is not None:
            worst = max(self.solve.per_joint_rms.items(), key=lambda kv: kv[1])
            text += (
                f", skeleton solve FK RMS {self.solve.rms_mm:.2f} mm"
                f" (worst {worst[0]} {worst[1]:.2f} mm), scale {self.solve.scale:.4g}"
            )
        return text


def export_take(
    source: str | PathLike[str],
    output: str | PathLike[str],
    *,
    skeleton: BvhFile | str | PathLike[str] | None = None,
    joint_markers: dict[str, str] | None = None,
    bones: Sequence[tuple[str, str]] | None = None,
    zeros_as_missing: bool = False,
    progress: Callable[[float], None] | None = None,
) -> ExportResult:
    """Read ``source`` (.trc/.c3d/.csv) and write ``output`` by its extension.

    A .bvh needs ``skeleton`` (a BvhFile or its path) or ``bones`` (``(parent, child)``
    marker names; the rest pose is the first complete frame). ``progress`` gets 0..1.
    """
    from openmocap_studio.io.bvh import BvhFile, read_bvh, write_bvh
    from openmocap_studio.io.writers import writer_for_path
    from openmocap_studio.pipeline.skeleton_solve import skeleton_from_bones, solve_skeleton

    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in EXPORT_TYPES:
        raise InputError(
            f"unknown output type {suffix or '(none)'!r} (use .trc, .c3d, .csv, .bvh)", output
        )
    if suffix == ".bvh" and skeleton is None and not bones:
        raise InputError("a BVH export needs a skeleton (--skeleton SKEL.bvh) or bones", output)
    if suffix != ".bvh":
        writer_for_path(output)  # a missing writer fails before the read
    trajectories = read_trajectories(source, zeros_as_missing=zeros_as_missing)
    if progress is not None:
        progress(0.1)
    if suffix != ".bvh":
        write_trajectories(trajectories, output)
        if progress is not None:
            progress(1.0)
        return ExportResult(output, trajectories.n_frames)
    if trajectories.units == "m":  # the solve and the file are in mm
        trajectories.xyz = trajectories.xyz * 1000.0
        trajectories.units = "mm"
    if skeleton is None:
        bvh = skeleton_from_bones(trajectories, list(bones or ()))
    else:
        bvh = skeleton if isinstance(skeleton, BvhFile) else read_bvh(skeleton)

    def solve_progress(fraction: float) -> None:
        if progress is not None:
            progress(0.1 + 0.85 * fraction)

    solve = solve_skeleton(trajectories, bvh, joint_markers, progress=solve_progress)
    write_bvh(solve.bvh, output)
    if progress is not None:
        progress(1.0)
    return ExportResult(output, trajectories.n_frames, solve)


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
