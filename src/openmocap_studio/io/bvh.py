"""BVH files: the full HIERARCHY (offsets, channels in any order per joint, End
Sites), the MOTION section when there is one, forward kinematics and a writer.

(:mod:`openmocap_studio.io.bvh_hierarchy` stays the light names-and-bones reader the
runtime's semantics use.)

Rotation convention (the one BVH tools use): a joint's channels are applied in
the order they are listed, each an intrinsic rotation about the joint's own axis,
so ``R = R(c1) @ R(c2) @ R(c3)``; positions are ``offset + translation channels``
in the parent's frame; world = parent world @ local.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.text_file import read_text_file

_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


@dataclass
class BvhJoint:
    """One ROOT/JOINT: ``offset`` (3,) in the parent's frame, ``channels`` in file
    order, ``parent`` index (-1 for the root), ``end_site`` offset (3,) or None."""

    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    end_site: np.ndarray | None = None


@dataclass
class BvhFile:
    """A skeleton and its motion: ``motion`` ``(F, C)`` float64 (degrees and file
    units, channels in joint order), ``frame_time`` seconds; F = 0 without MOTION."""

    joints: list[BvhJoint]
    motion: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    frame_time: float = 0.0

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions ``(F, J, 3)`` and rotations ``(F, J, 3, 3)`` (F = 1 with
        the rest pose when there is no motion)."""
        motion = self.motion if len(self.motion) else np.zeros((1, self.n_channels))
        f = len(motion)
        pos = np.zeros((f, len(self.joints), 3))
        rot = np.zeros((f, len(self.joints), 3, 3))
        col = 0
        for j, joint in enumerate(self.joints):
            local_r = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
            local_t = np.broadcast_to(joint.offset, (f, 3)).copy()
            for name in joint.channels:
                value = motion[:, col]
                col += 1
                axis = "XYZ".index(name[0])
                if name.endswith("position"):
                    local_t[:, axis] += value
                else:
                    local_r = local_r @ _axis_rotation(axis, np.radians(value))
            if joint.parent < 0:
                rot[:, j], pos[:, j] = local_r, local_t
            else:
                p = joint.parent
                rot[:, j] = rot[:, p] @ local_r
                pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], local_t)
        return pos, rot

    def end_site_positions(self) -> dict[str, np.ndarray]:
        """``{joint name: (F, 3)}`` world positions of the End Sites."""
        pos, rot = self.forward_kinematics()
        return {
            joint.name: pos[:, j] + rot[:, j] @ joint.end_site
            for j, joint in enumerate(self.joints)
            if joint.end_site is not None
        }


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about X, Y or Z by ``angle`` (F,) rad."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((len(angle), 3, 3))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    r[:, axis, axis] = 1.0
    r[:, i, i], r[:, i, k], r[:, k, i], r[:, k, k] = c, -s, s, c
    return r


def read_bvh(path: str | PathLike[str]) -> BvhFile:
    """Read a BVH file (with or without MOTION). InputError naming the file and line."""
    path = Path(path)
    return parse_bvh(read_text_file(path, "BVH text file"), path)


def parse_bvh(text: str, source: str | PathLike[str] = "BVH") -> BvhFile:
    """Parse BVH text (see :func:`read_bvh`)."""
    lines = text.splitlines()
    tokens: list[tuple[int, str]] = []
    motion_line = None
    for n, line in enumerate(lines, 1):
        if line.strip().upper().startswith("MOTION"):
            motion_line = n
            break
        tokens.extend((n, t) for t in line.replace("{", " { ").replace("}", " } ").split())
    if not tokens or tokens[0][1].upper() != "HIERARCHY":
        raise InputError("does not start with HIERARCHY (not a BVH file)", source)
    joints: list[BvhJoint] = []
    stack: list[int | None] = []  # joint index, or None inside an End Site
    i = 1

    def need(k: int, what: str) -> list[str]:
        if i + k > len(tokens):
            raise InputError(f"line {tokens[-1][0]}: file ends inside {what}", source)
        return [t for _, t in tokens[i : i + k]]

    def number(tok: str, line: int) -> float:
        try:
            return float(tok)
        except ValueError:
            raise InputError(f"line {line}: {tok!r} is not a number", source) from None

    while i < len(tokens):
        line, tok = tokens[i]
        word = tok.upper()
        if word in ("ROOT", "JOINT"):
            if (word == "ROOT") != (not stack) or (stack and stack[-1] is None):
                raise InputError(f"line {line}: {tok} in the wrong place", source)
            name = need(2, tok)[1]
            parent = stack[-1] if stack else -1
            joints.append(BvhJoint(name, parent, np.zeros(3), []))  # type: ignore[arg-type]
            stack.append(len(joints) - 1)
            i += 2
        elif word == "END":
            if not stack or stack[-1] is None:
                raise InputError(f"line {line}: End Site outside a joint", source)
            stack.append(None)
            i += 2
        elif word == "{":
            i += 1
        elif word == "}":
            if not stack:
                raise InputError(f"line {line}: unbalanced '}}'", source)
            stack.pop()
            i += 1
        elif word == "OFFSET":
            values = np.array([number(t, line) for t in need(4, "OFFSET")[1:]])
            if not stack:
                raise InputError(f"line {line}: OFFSET outside a joint", source)
            if stack[-1] is None:
                joints[stack[-2]].end_site = values  # type: ignore[index]
            else:
                joints[stack[-1]].offset = values
            i += 4
        elif word == "CHANNELS":
            count = int(number(need(2, "CHANNELS")[1], line))
            names = need(2 + count, "CHANNELS")[2:]
            bad = [c for c in names if c not in _CHANNELS]
            if bad or stack[-1] is None:
                raise InputError(f"line {line}: bad channels {bad or names}", source)
            joints[stack[-1]].channels = names  # type: ignore[index]
            i += 2 + count
        else:
            raise InputError(f"line {line}: unexpected {tok!r}", source)
    if stack:
        raise InputError("unbalanced braces: a joint is not closed", source)
    if not joints:
        raise InputError("no ROOT joint", source)
    bvh = BvhFile(joints)
    if motion_line is None:
        return bvh
    rest = lines[motion_line:]
    try:
        frames = int(rest[0].split(":")[1])
        bvh.frame_time = float(rest[1].split(":")[1])
    except (IndexError, ValueError):
        raise InputError(
            f"line {motion_line + 1}: expected 'Frames:' and 'Frame Time:'", source
        ) from None
    rows = [r.split() for r in rest[2:] if r.strip()]
    if len(rows) < frames:
        raise InputError(f"MOTION says {frames} frames but holds {len(rows)}", source)
    try:
        motion = np.array(rows[:frames], np.float64)
    except ValueError:
        raise InputError("MOTION rows have differing lengths or non-numbers", source) from None
    if motion.size and motion.shape[1] != bvh.n_channels:
        raise InputError(
            f"MOTION rows have {motion.shape[1]} values, HIERARCHY {bvh.n_channels} channels",
            source,
        )
    bvh.motion = motion.reshape(frames, bvh.n_channels)
    return bvh


def write_bvh(bvh: BvhFile, path: str | PathLike[str]) -> None:
    """Write ``bvh`` (tabs, 6 decimals; MOTION only when it has frames)."""
    children: dict[int, list[int]] = {}
    for j, joint in enumerate(bvh.joints):
        children.setdefault(joint.parent, []).append(j)
    out = ["HIERARCHY"]

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(j: int, depth: int) -> None:
        joint, pad = bvh.joints[j], "\t" * depth
        out.append(f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {fmt(joint.offset)}")
        if joint.channels:
            out.append(f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}")
        for c in children.get(j, []):
            emit(c, depth + 1)
        if joint.end_site is not None:
            out.extend(
                [
                    f"{pad}\tEnd Site",
                    f"{pad}\t{{",
                    f"{pad}\t\tOFFSET {fmt(joint.end_site)}",
                    f"{pad}\t}}",
                ]
            )
        out.append(f"{pad}}}")

    emit(children[-1][0], 0)
    if len(bvh.motion):
        out += ["MOTION", f"Frames: {len(bvh.motion)}", f"Frame Time: {bvh.frame_time:.8f}"]
        out += [" ".join(f"{x:.6f}" for x in row) for row in bvh.motion]
    Path(path).write_text("\n".join(out) + "\n")
