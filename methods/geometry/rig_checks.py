"""Is a calibrated rig one a smoother or a triangulation can use? Checked once, where a calibration is read.

A calibration file can be well formed and still describe no usable rig: every camera at one centre, three
identical cameras, a focal length of 1e-300 px or a distortion of -5.8e200. Each gives empty or absurd output
(NaN 3D points, reprojections of 1e7 px, variances of 1e14) rather than an error. `rig_problems` lists what
is wrong, one entry per camera and check; `benchmark`'s readers refuse such a rig with one line, or warn with
``allow_degenerate_rig=true`` for the rare real rig that needs it.

The bounds are generous on purpose: real rigs include telephoto cameras (f = 1e5 px on a 40000-px sensor),
lenses whose k3 is -500, and principal points off the image centre.

- focal lengths: ``FOCAL_RATIO[0] <= f / (longer image side) <= FOCAL_RATIO[1]``;
- principal point: within one image size of the image (``-w <= cx <= 2w``, same for y);
- skew: ``|K[0, 1]| <= fx``;
- distortion: every coefficient within ``±MAX_DISTORTION``;
- rotation: the Rodrigues angle ``|r| <= MAX_ROTATION`` rad (any rotation is one of at most pi);
- camera centres pairwise apart by more than ``1e-9`` of the rig's size;
- every camera has another whose centre subtends at least ``MIN_BASELINE_DEG`` at the rig's working point
  (the point nearest every camera's optical axis; with parallel axes, in front of the cameras at the rig's
  size), so every view can be triangulated with some other view.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from methods.geometry.camera import CameraRig

__all__ = [
    "RigProblem",
    "rig_problems",
    "working_point",
    "FOCAL_RATIO",
    "MAX_DISTORTION",
    "MAX_ROTATION",
    "MIN_BASELINE_DEG",
]

FOCAL_RATIO = (1e-2, 1e3)
MAX_DISTORTION = 1e4
MAX_ROTATION = 1e3
MIN_BASELINE_DEG = 0.5


class RigProblem(NamedTuple):
    """One failed check: the camera, the check's name and what was found."""

    camera: str
    check: str
    detail: str

    def __str__(self) -> str:
        return f"camera {self.camera!r}: {self.check}: {self.detail}"


def working_point(rig: CameraRig) -> np.ndarray:
    """The point nearest all optical axes in the least-squares sense; with (nearly) parallel axes, the centres'
    mean moved along the mean viewing direction by the rig's size (or 1 unit for a rig of one centre)."""
    centres = np.stack([c.center for c in rig])
    axes = np.stack([c.rotation_matrix[2] for c in rig])  # each camera's viewing direction in the world
    a = sum(np.eye(3) - np.outer(d, d) for d in axes)
    b = sum((np.eye(3) - np.outer(d, d)) @ c for d, c in zip(axes, centres))
    if np.linalg.cond(a) < 1e8:
        return np.linalg.solve(a, b)
    size = float(np.max(np.linalg.norm(centres - centres.mean(0), axis=1))) or 1.0
    return centres.mean(0) + size * axes.mean(0)


def rig_problems(rig: CameraRig) -> list[RigProblem]:
    """Every check of the module docstring that a rig fails (empty: the rig is usable)."""
    problems: list[RigProblem] = []
    for cam in rig:
        fx, fy, skew, cx, cy = cam.matrix[0, 0], cam.matrix[1, 1], cam.matrix[0, 1], cam.matrix[0, 2], cam.matrix[1, 2]
        w, h = cam.size
        side = max(w, h)
        for name, f in (("fx", fx), ("fy", fy)):
            if not FOCAL_RATIO[0] <= f / side <= FOCAL_RATIO[1]:
                problems.append(
                    RigProblem(
                        cam.name,
                        "focal length",
                        f"{name} = {f:.6g} px is {f / side:.3g} x the longer image side {side} px "
                        f"(plausible: {FOCAL_RATIO[0]:g} to {FOCAL_RATIO[1]:g})",
                    )
                )
        if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
            problems.append(
                RigProblem(
                    cam.name,
                    "principal point",
                    f"({cx:.6g}, {cy:.6g}) px lies more than one image size ({w} x {h}) outside the image",
                )
            )
        if abs(skew) > fx:
            problems.append(RigProblem(cam.name, "skew", f"{skew:.6g} px exceeds fx = {fx:.6g} px"))
        worst = float(np.max(np.abs(cam.dist)))
        if worst > MAX_DISTORTION:
            problems.append(
                RigProblem(cam.name, "distortion", f"a coefficient of {worst:.6g} (bound ±{MAX_DISTORTION:g})")
            )
        angle = float(np.linalg.norm(cam.rvec))
        if angle > MAX_ROTATION:
            problems.append(
                RigProblem(cam.name, "rotation", f"Rodrigues angle {angle:.6g} rad (bound {MAX_ROTATION:g})")
            )
    if problems or len(rig) < 2:
        return problems  # the geometry below needs sane cameras
    centres = np.stack([c.center for c in rig])
    size = max(1.0, float(np.max(np.abs(centres))))
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    names = rig.names
    for i, j in zip(*np.triu_indices(len(rig), 1)):
        if gaps[i, j] <= 1e-9 * size:
            problems.append(RigProblem(names[j], "camera centre", f"at the centre of camera {names[i]!r}"))
    if problems:
        return problems
    point = working_point(rig)
    rays = centres - point
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    angles = np.degrees(np.arccos(np.clip(rays @ rays.T, -1.0, 1.0)))
    np.fill_diagonal(angles, 0.0)
    for v, name in enumerate(names):
        if angles[v].max() < MIN_BASELINE_DEG:
            problems.append(
                RigProblem(
                    name,
                    "baseline",
                    f"no other camera is more than {angles[v].max():.3g}° away at the rig's working point "
                    f"(needed: {MIN_BASELINE_DEG:g}°), so its view cannot be triangulated",
                )
            )
    return problems
