"""Skeleton solve: labelled 3D joint markers + a BVH skeleton -> a BVH that plays the capture.

The markers are named after the skeleton's joints (the original's semantic model) or
mapped to them with ``{joint name: marker name}``. Two steps:

1. **Scale**: each bone's length is the median distance between its two joints'
   markers; its direction stays the skeleton's rest offset. Bones without both
   markers (and End Sites) are scaled by the median ratio of the measured bones.
2. **Per-frame rotations**, root first: the root's translation puts it on its
   marker; each joint's world rotation aligns its rest offsets to the observed
   directions of its *targets* (its children, or through a zero-length child the
   grandchildren, so a pelvis whose hip joints sit on it is still oriented by the
   hips). With two or more non-collinear targets it is a least-squares (Kabsch)
   rotation; with one it is the minimal rotation from the previous frame's pose
   (the twist about the bone, which positions cannot tell, is kept). A target
   missing in a frame is replaced by its own targets, placed with its previous
   local rotation; a joint with none left holds its previous local rotation.

Directions are measured from the *solved* joint position, not the joint's marker, so
errors do not pile up along a chain. Output units are the markers' units (mm).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from openmocap_studio.errors import InputError
from openmocap_studio.io.bvh import BvhFile, BvhJoint
from openmocap_studio.model.trajectory import MarkerTrajectories

_ZERO = 1e-9  # a rest offset shorter than this (file units) is a zero-length bone


@dataclass
class SkeletonSolve:
    """The result of :func:`solve_skeleton`.

    Attributes:
        bvh: the scaled skeleton with its MOTION (``(F, C)`` degrees / marker units).
        joint_markers: ``{joint name: marker name}`` used.
        scale: median bone-length ratio, marker units per skeleton unit.
        rms_mm: RMS distance between the solved joints (forward kinematics) and their
            markers over every present sample, in marker units.
        per_joint_rms: ``{joint name: RMS}`` of the same.
        held: ``(F, J)`` bool, joints whose rotation was held from the previous frame.
    """

    bvh: BvhFile
    joint_markers: dict[str, str]
    scale: float
    rms_mm: float
    per_joint_rms: dict[str, float]
    held: np.ndarray


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest ``(3, 3)`` rotation turning direction ``a`` (3,) onto ``b`` (3,)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite: half a turn about any axis perpendicular to a.
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * ((1 - c) / s**2)


def _kabsch(rest: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Rotation R minimising ``sum |R rest_i - observed_i|^2``; ``(K, 3)`` each."""
    u, _, vt = np.linalg.svd(observed.T @ rest)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _targets(
    joints: list[BvhJoint], children: list[list[int]]
) -> list[list[tuple[int, list[int]]]]:
    """Per joint: ``(target joint, path of zero-length joints between)`` — its children,
    reached through zero-length children (whose own rotation then counts as identity
    for this joint's fit)."""
    out: list[list[tuple[int, list[int]]]] = []
    for j in range(len(joints)):
        found: list[tuple[int, list[int]]] = []
        stack = [(c, []) for c in children[j]]
        while stack:
            c, path = stack.pop()
            if np.linalg.norm(joints[c].offset) > _ZERO:
                found.append((c, path))
            else:
                stack.extend((g, [*path, c]) for g in children[c])
        out.append(found)
    return out


def _rotation_channels(joint: BvhJoint) -> str:
    """The joint's rotation axes in channel order (``""`` or e.g. ``"ZYX"``)."""
    axes = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
    if axes and sorted(axes) != ["X", "Y", "Z"]:
        raise InputError(
            f"joint {joint.name!r} has rotation channels {axes!r} (the solve needs 0 or 3)",
            "skeleton",
        )
    return axes


def solve_skeleton(
    trajectories: MarkerTrajectories,
    skeleton: BvhFile,
    joint_markers: dict[str, str] | None = None,
    progress: Callable[[float], None] | None = None,
) -> SkeletonSolve:
    """Scale ``skeleton`` to the subject in ``trajectories`` and solve its motion.

    Args:
        trajectories: ``(F, M, 3)`` labelled markers (NaN where missing), in mm.
        skeleton: a BVH skeleton (its MOTION, if any, is ignored); the rest pose is its
            offsets. Every joint needs no rotation channels or all three.
        joint_markers: ``{joint name: marker name}``; joints not given use the marker
            of their own name when there is one. The root needs a marker.
        progress: called with the fraction of frames solved (0..1) now and then.

    Returns:
        A :class:`SkeletonSolve` whose ``bvh`` has ``frame_time = 1 / rate``.
    """
    joints = skeleton.joints
    names = [j.name for j in joints]
    mapping = dict(joint_markers or {})
    unknown = [j for j in mapping if j not in names]
    if unknown:
        raise InputError(f"joints {unknown} are not in the skeleton", "marker-set mapping")
    for name in names:
        if name not in mapping and name in trajectories.names:
            mapping[name] = name
    missing = [m for m in mapping.values() if m not in trajectories.names]
    if missing:
        raise InputError(f"markers {missing} are not in the trajectories", "marker-set mapping")
    if names[0] not in mapping:
        raise InputError(f"no marker for the root joint {names[0]!r}", "marker-set mapping")
    axes = [_rotation_channels(j) for j in joints]
    n_frames, n_joints = trajectories.n_frames, len(joints)
    if n_frames == 0:
        raise InputError("no frames to solve", "trajectories")

    # Observed joint positions (F, J, 3); NaN for joints without a marker.
    obs = np.full((n_frames, n_joints, 3), np.nan)
    for j, name in enumerate(names):
        if name in mapping:
            obs[:, j] = trajectories.marker(mapping[name])
    children: list[list[int]] = [[] for _ in joints]
    for j, joint in enumerate(joints[1:], 1):
        children[joint.parent].append(j)

    # 1. Scale: bone lengths from the median marker distances.
    ratios, lengths = [], {}
    for j, joint in enumerate(joints[1:], 1):
        rest = float(np.linalg.norm(joint.offset))
        dist = np.linalg.norm(obs[:, j] - obs[:, joint.parent], axis=1)
        dist = dist[np.isfinite(dist)]
        if rest > _ZERO and len(dist):
            lengths[j] = float(np.median(dist))
            ratios.append(lengths[j] / rest)
    if not ratios:
        raise InputError("no bone has markers at both ends: cannot scale", "trajectories")
    scale = float(np.median(ratios))
    scaled: list[BvhJoint] = []
    for j, joint in enumerate(joints):
        rest = float(np.linalg.norm(joint.offset))
        offset = joint.offset * (lengths[j] / rest if j in lengths else scale)
        end = None if joint.end_site is None else joint.end_site * scale
        scaled.append(BvhJoint(joint.name, joint.parent, offset, list(joint.channels), end))

    # 2. Rotations, frame by frame, parents before children (file order).
    targets = _targets(scaled, children)
    local = np.broadcast_to(np.eye(3), (n_joints, 3, 3)).copy()  # previous frame's
    world_r = np.zeros((n_joints, 3, 3))
    world_p = np.zeros((n_joints, 3))
    root_t = np.zeros(3)
    out_local = np.zeros((n_frames, n_joints, 3, 3))
    out_root = np.zeros((n_frames, 3))
    held = np.zeros((n_frames, n_joints), bool)
    # The root moves only along the axes it has position channels for.
    movable = np.array([f"{a}position" in joints[0].channels for a in "XYZ"], np.float64)
    for f in range(n_frames):
        if progress is not None and f % 100 == 0:
            progress(f / n_frames)
        if np.all(np.isfinite(obs[f, 0])):
            root_t = (obs[f, 0] - scaled[0].offset) * movable
        else:
            held[f, 0] = True
        for j, joint in enumerate(scaled):
            parent_r = np.eye(3) if joint.parent < 0 else world_r[joint.parent]
            world_p[j] = (
                root_t + joint.offset
                if joint.parent < 0
                else world_p[joint.parent] + parent_r @ joint.offset
            )
            start = parent_r @ local[j]
            # Rest vectors in j's frame to its present targets; a missing target is
            # replaced by its own targets, placed with its previous local rotation.
            rest_v, obs_v = [], []
            stack = [(k, np.eye(3), np.zeros(3), path) for k, path in targets[j]]
            while stack:
                k, turn, base, path = stack.pop()
                vec = base + turn @ sum((scaled[p].offset for p in path), scaled[k].offset)
                if np.all(np.isfinite(obs[f, k])):
                    rest_v.append(vec)
                    obs_v.append(obs[f, k] - world_p[j])
                else:
                    stack.extend((g, turn @ local[k], vec, gp) for g, gp in targets[k])
            if not axes[j]:
                world_r[j] = parent_r  # no rotation channels: the joint cannot turn
                continue
            if not rest_v:
                held[f, j] = bool(targets[j])
                world_r[j] = start
                continue
            rest_a, obs_a = np.array(rest_v), np.array(obs_v)
            sv = np.linalg.svd(rest_a, compute_uv=False)
            if len(rest_a) >= 2 and sv[1] > 1e-3 * sv[0]:
                world_r[j] = _kabsch(rest_a, obs_a)
            else:  # one direction: minimal turn from the previous pose keeps the twist
                predicted = start @ rest_a.sum(axis=0)
                world_r[j] = _rotation_between(predicted, obs_a.sum(axis=0)) @ start
            local[j] = parent_r.T @ world_r[j]
        out_local[f] = local
        out_root[f] = root_t

    motion = _motion(scaled, axes, out_local, out_root)
    bvh = BvhFile(scaled, motion, 1.0 / trajectories.rate_hz)
    pos, _ = bvh.forward_kinematics()
    err = np.linalg.norm(pos - obs, axis=2)
    per_joint = {
        names[j]: float(np.sqrt(np.nanmean(err[:, j] ** 2)))
        for j in range(n_joints)
        if np.isfinite(err[:, j]).any()
    }
    rms = float(np.sqrt(np.nanmean(err**2)))
    if progress is not None:
        progress(1.0)
    return SkeletonSolve(bvh, mapping, scale, rms, per_joint, held)


def _motion(
    joints: list[BvhJoint], axes: list[str], local: np.ndarray, root_t: np.ndarray
) -> np.ndarray:
    """MOTION ``(F, C)``: each joint's channels in file order from ``local`` ``(F, J, 3, 3)``
    and the root translation ``(F, 3)`` (other position channels 0: the offset is the bone)."""
    columns = []
    for j, joint in enumerate(joints):
        angles = {}
        if axes[j]:
            # Uppercase = intrinsic in scipy: R = R(a1) R(a2) R(a3), BVH's convention.
            euler = Rotation.from_matrix(local[:, j]).as_euler(axes[j], degrees=True)
            euler = np.degrees(np.unwrap(np.radians(euler), axis=0))  # no 360-degree jumps
            angles = {a: euler[:, i] for i, a in enumerate(axes[j])}
        for channel in joint.channels:
            axis = channel[0]
            if channel.endswith("rotation"):
                columns.append(angles[axis])
            elif joint.parent < 0:
                columns.append(root_t[:, "XYZ".index(axis)])
            else:
                columns.append(np.zeros(len(local)))
    return np.stack(columns, axis=1) if columns else np.zeros((len(local), 0))


def skeleton_from_bones(
    trajectories: MarkerTrajectories, bones: Sequence[tuple[str, str]]
) -> BvhFile:
    """A BVH skeleton (no MOTION) for markers joined by ``(parent, child)`` bones: the
    rest pose is the first frame where all its markers are present (world-aligned
    offsets), the root has 6 channels, the others ``Zrotation Xrotation Yrotation``.

    For the studio's semantics (names and bones without a BVH file). InputError when
    the bones do not form one tree over markers in ``trajectories``.
    """
    parent_of: dict[str, str] = {}
    for parent, child in bones:
        if child in parent_of:
            raise InputError(f"{child!r} has two parents", "bones")
        parent_of[child] = parent
    used = list(dict.fromkeys(n for bone in bones for n in bone))
    roots = [n for n in used if n not in parent_of]
    if len(roots) != 1:
        raise InputError(
            f"the bones need exactly one root, found {roots or 'none (a loop)'}", "bones"
        )
    absent = [n for n in used if n not in trajectories.names]
    if absent:
        raise InputError(f"bones name markers {absent} not in the trajectories", "bones")
    order: list[str] = []
    pending = roots[:]
    while pending:  # depth first, so the file's joint order is a valid hierarchy
        name = pending.pop()
        order.append(name)
        pending.extend(reversed([c for p, c in bones if p == name]))
    xyz = np.stack([trajectories.marker(n) for n in order], axis=1)
    full = np.flatnonzero(np.all(np.isfinite(xyz), axis=(1, 2)))
    if not len(full):
        raise InputError("no frame has all the skeleton's markers", "trajectories")
    rest = xyz[full[0]]
    index = {n: i for i, n in enumerate(order)}
    joints = []
    for i, name in enumerate(order):
        parent = index[parent_of[name]] if name in parent_of else -1
        offset = rest[i] - rest[parent] if parent >= 0 else np.zeros(3)
        channels = ["Zrotation", "Xrotation", "Yrotation"]
        if parent < 0:
            channels = ["Xposition", "Yposition", "Zposition", *channels]
        joints.append(BvhJoint(name, parent, offset, channels))
    for i, joint in enumerate(joints):
        kids = [k for k in joints if k.parent == i]
        if not kids and joint.parent >= 0:
            # Leaves get an End Site (BVH readers expect one): a tenth of the bone further.
            joint.end_site = joint.offset * 0.1
    return BvhFile(joints)
