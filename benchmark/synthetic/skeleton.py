"""Helpers to build an animal out of primitives: a scene builder, body frames, two-link IK, surface points.

An animal module computes joint trajectories ``(T, 3)`` and hands them to `SceneBuilder`, which keeps
capsules, ellipsoids and keypoints (with the primitives each keypoint belongs to) and packs them into a
`Scene` with the keypoints in the requested order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from benchmark.synthetic.primitives import Capsules, Ellipsoids, Scene, Texture

__all__ = [
    "SceneBuilder",
    "BodyFrame",
    "two_link_ik",
    "surface_point",
    "rot_x",
    "rot_y",
    "rot_z",
    "unit",
    "soft_min_distance",
]


def unit(v: Float[np.ndarray, "*B 3"]) -> Float[np.ndarray, "*B 3"]:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _rot(angle: np.ndarray, i: int, j: int) -> np.ndarray:
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    out[..., :, :] = np.eye(3)
    out[..., i, i], out[..., j, j] = c, c
    out[..., i, j], out[..., j, i] = -s, s
    return out


def rot_x(angle: np.ndarray) -> Float[np.ndarray, "*B 3 3"]:
    """Rotation by ``angle`` (rad) about x (roll)."""
    return _rot(angle, 1, 2)


def rot_y(angle: np.ndarray) -> Float[np.ndarray, "*B 3 3"]:
    """Rotation about y; positive angles turn +x towards -z (nose down for x forward, z up)."""
    return _rot(angle, 2, 0)


def rot_z(angle: np.ndarray) -> Float[np.ndarray, "*B 3 3"]:
    """Rotation about z (yaw), +x towards +y."""
    return _rot(angle, 0, 1)


def two_link_ik(
    root: Float[np.ndarray, "T 3"],
    tip: Float[np.ndarray, "T 3"],
    len1: float,
    len2: float,
    bend: Float[np.ndarray, "T 3"],
    memory: float = 0.0,
) -> Float[np.ndarray, "T 3"]:
    """Middle joint of a two-segment limb from its root to its tip (law of cosines).

    The middle joint lies in the plane of ``tip - root`` and ``bend``, on the ``bend`` side. With ``memory``
    > 0 the bend direction of frame t is ``bend[t] + memory * w[t-1]`` (``w``: the previous frame's unit
    direction of the joint off the root-tip line), so the joint stays on its side instead of flipping when
    ``tip - root`` passes through ``bend``. Near full
    extension the root-tip distance is capped smoothly below the limb's length (so a tip out of reach is
    pulled in along the root-tip line, without a kink in the motion).

    Returns:
        The middle joint ``(T, 3)``; ``|mid - root| = len1`` and ``|tip' - mid| = len2``.
    """
    axis = tip - root
    dist = np.linalg.norm(axis, axis=-1, keepdims=True)
    u = axis / np.maximum(dist, 1e-12)
    hi, width = (len1 + len2) * 0.995, 0.02 * (len1 + len2)
    dist = hi - width * np.logaddexp(0.0, (hi - dist) / width)  # smooth cap below full extension
    dist = np.maximum(dist, abs(len1 - len2) * 1.01 + 1e-9)
    if memory > 0:
        w = np.empty_like(u)
        prev = np.zeros(3)
        for t in range(len(u)):
            hint = bend[t] + memory * prev
            prev = unit(hint - np.dot(hint, u[t]) * u[t])
            w[t] = prev
    else:
        w = unit(bend - np.sum(bend * u, axis=-1, keepdims=True) * u)
    cos_a = np.clip((len1**2 + dist**2 - len2**2) / (2 * len1 * dist), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a**2)
    return root + len1 * (cos_a * u + sin_a * w)


def soft_min_distance(root: np.ndarray, tip: np.ndarray, minimum: float, width: float) -> np.ndarray:
    """``tip`` pushed away from ``root`` so that their distance stays above ~``minimum``, smoothly.

    The new distance is ``minimum + width * softplus((d - minimum) / width)``: equal to d far above the
    minimum, never below it, and infinitely differentiable (a hard clamp would put kinks in the motion).
    """
    axis = tip - root
    dist = np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
    soft = minimum + width * np.logaddexp(0.0, (dist - minimum) / width)
    return root + axis * (soft / dist)


def reach(root: np.ndarray, tip: np.ndarray, length: float) -> np.ndarray:
    """``tip`` pulled towards ``root`` so that it lies within ``length`` of it."""
    axis = tip - root
    dist = np.linalg.norm(axis, axis=-1, keepdims=True)
    return root + axis * np.minimum(1.0, length / np.maximum(dist, 1e-12))


def surface_point(
    center: Float[np.ndarray, "T 3"],
    rotation: Float[np.ndarray, "T 3 3"],
    axes: Sequence[float],
    direction_local: Sequence[float],
    lift: float = 0.0,
) -> Float[np.ndarray, "T 3"]:
    """Point on an ellipsoid's surface along a local direction, raised by ``lift`` along that direction."""
    axes = np.asarray(axes, dtype=np.float64)
    d = unit(np.asarray(direction_local, dtype=np.float64))
    scale = 1.0 / np.sqrt(np.sum((d / axes) ** 2))
    local = d * (scale + lift)
    return center + np.einsum("tij,j->ti", rotation, local)


class BodyFrame(NamedTuple):
    """A body part's frame over time: its centre ``(T, 3)`` and rotation ``(T, 3, 3)`` (columns = its axes)."""

    center: Float[np.ndarray, "T 3"]
    rotation: Float[np.ndarray, "T 3 3"]

    def point(self, local: Sequence[float]) -> Float[np.ndarray, "T 3"]:
        """World position of the point fixed at ``local`` in the part: ``center + rotation @ local``."""
        return self.center + np.einsum("tij,j->ti", self.rotation, np.asarray(local, dtype=float))


def _texture(rows: Sequence[tuple]) -> Texture:
    """One `Texture` from per-primitive ``(albedo, amp, freq)``."""
    albedo, amp, freq = zip(*rows)
    return Texture(
        np.array(albedo, dtype=np.float64), np.array(amp, dtype=np.float64), np.array(freq, dtype=np.float64)
    )


class SceneBuilder:
    """Collects primitives and keypoints over T frames, then packs them into a `Scene`."""

    def __init__(self, n_frames: int):
        self.n_frames = n_frames
        self._caps: list[tuple] = []  # (a, b, radius)
        self._ells: list[tuple] = []  # (center, rotation, axes, pattern kind)
        self._cap_textures: list[tuple] = []  # (albedo, amp, freq) per primitive
        self._ell_textures: list[tuple] = []
        self._kps: dict[str, tuple] = {}

    def _time(self, x: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        return np.broadcast_to(np.asarray(x, dtype=np.float64), (self.n_frames, *shape)).copy()

    def capsule(self, a, b, radius: float, albedo, stripe_amp: float = 0.0, stripe_freq: float = 0.0) -> tuple:
        """Add a capsule from ``a`` to ``b`` (``(T, 3)`` or ``(3,)``); returns its handle."""
        self._caps.append((self._time(a, (3,)), self._time(b, (3,)), radius))
        self._cap_textures.append((albedo, stripe_amp, stripe_freq))
        return ("cap", len(self._caps) - 1)

    def chain(self, points: Sequence[np.ndarray], radii: Sequence[float], albedo, **texture) -> list[tuple]:
        """Capsules joining consecutive points."""
        return [self.capsule(p, q, r, albedo, **texture) for p, q, r in zip(points[:-1], points[1:], radii)]

    def ellipsoid(self, center, rotation, axes, albedo, kind: int = 0, amp: float = 0.0, *, freq: float = 0.0) -> tuple:
        """Add an ellipsoid (rotation columns = its axes in the world); returns its handle."""
        self._ells.append((self._time(center, (3,)), self._time(rotation, (3, 3)), axes, kind))
        self._ell_textures.append((albedo, amp, freq))
        return ("ell", len(self._ells) - 1)

    def keypoint(self, name: str, position, radius: float, owners: Sequence[tuple] = ()) -> None:
        """Add a keypoint; ``owners`` are the handles of the primitives that never occlude it."""
        if name in self._kps:
            raise ValueError(f"keypoint {name!r} added twice")
        self._kps[name] = (self._time(position, (3,)), radius, tuple(owners))

    def move(self, rotation: Float[np.ndarray, "T 3 3"], translation: Float[np.ndarray, "T 3"], about) -> None:
        """Move everything added so far rigidly: ``x -> R_t (x - about) + about + translation_t``.

        Props added afterwards (a treadmill, a ball) stay where they are; the keypoints move with the body.
        """
        about = np.asarray(about, dtype=np.float64)
        rotation, translation = self._time(rotation, (3, 3)), self._time(translation, (3,))

        def point(x: np.ndarray) -> np.ndarray:
            return np.einsum("tij,tj->ti", rotation, x - about) + about + translation

        self._caps = [(point(a), point(b), r) for a, b, r in self._caps]
        self._ells = [(point(c), rotation @ rot, axes, kind) for c, rot, axes, kind in self._ells]
        self._kps = {name: (point(x), r, owners) for name, (x, r, owners) in self._kps.items()}

    @property
    def keypoint_names(self) -> list[str]:
        return list(self._kps)

    def build(self, keypoint_names: Sequence[str] | None = None) -> Scene:
        """The scene, with the keypoints ``keypoint_names`` (default: all, in the order added)."""
        names = list(self._kps) if keypoint_names is None else list(keypoint_names)
        unknown = [n for n in names if n not in self._kps]
        if unknown:
            raise KeyError(f"unknown keypoints {unknown}; this animal has {list(self._kps)}")
        n_caps = len(self._caps)
        a, b, radius = zip(*self._caps)
        caps = Capsules(np.stack(a, axis=1), np.stack(b, axis=1), np.array(radius, dtype=np.float64),
                        _texture(self._cap_textures))  # fmt: skip
        center, rotation, axes, kinds = zip(*self._ells)
        ells = Ellipsoids(np.stack(center, axis=1), np.stack(rotation, axis=1), np.array(axes, dtype=np.float64),
                          np.array(kinds, dtype=np.int64), _texture(self._ell_textures))  # fmt: skip
        owner = np.zeros((len(names), n_caps + len(self._ells)), dtype=bool)
        for k, name in enumerate(names):
            for kind, i in self._kps[name][2]:
                owner[k, i if kind == "cap" else n_caps + i] = True
        return Scene(
            capsules=caps,
            ellipsoids=ells,
            keypoints=np.stack([self._kps[n][0] for n in names], axis=1),
            keypoint_radius=np.array([self._kps[n][1] for n in names], dtype=np.float64),
            keypoint_owner=owner,
        )
