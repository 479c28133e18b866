"""DANNCE's ``label3d_dannce.mat`` (Label3D's output): the rig in MATLAB's convention, and 2D and 3D labels.

What the file stores, per camera ``i`` (``params{i}``) and in MATLAB's conventions:

- ``K``: the intrinsics transposed, ``[[fx, 0, 0], [s, fy, 0], [cx, cy, 1]]`` with a skew term ``s``;
- ``r`` (3, 3) and ``t`` (1, 3): row vectors, camera point = world point · r + t;
- ``RDistort`` (k1, k2, k3) and ``TDistort`` (p1, p2): Brown-Conrady, the same model as OpenCV's;
- pixel coordinates are MATLAB's: the centre of the top-left pixel is (1, 1).

``labelData{i}`` holds ``data_2d`` (frames × 2K, x and y interleaved per keypoint), ``data_3d`` (frames × 3K,
the same in every camera's entry), ``data_frame`` and ``data_sampleID``. The conversion is exact: ``K`` →
``K.T``, ``R = r.T``, ``tvec = t``, distortion ``[k1, k2, p1, p2, k3]``, and both the principal point and the 2D
labels move by −1 px to OpenCV's origin (the centre of the top-left pixel at (0, 0)), so projecting the 3D
labels through the written rig gives the written 2D labels. The file does not store the image size:
``image_size=[W, H]`` gives it, otherwise twice the principal point is taken and said so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.io

from benchmark.convert.session import ConvertInputError, Session, ViewTable
from methods.geometry import Camera, CameraRig

__all__ = ["MATLAB_ORIGIN", "read_dannce"]

MATLAB_ORIGIN = 1.0  # MATLAB's pixel centres start at 1, OpenCV's at 0


def _text(value) -> str:
    return str(np.asarray(value).ravel()[0])


def _cell(m: dict, key: str, path: Path) -> list:
    if key not in m:
        raise ConvertInputError(
            f"{path}: not a label3d_dannce.mat: no {key!r} (it holds {sorted(k for k in m if not k.startswith('__'))})"
        )
    return [np.asarray(c).ravel()[0] for c in np.asarray(m[key], dtype=object).ravel()]


def _field(struct, name: str, path: Path, where: str) -> np.ndarray:
    try:
        return np.asarray(struct[name][0, 0] if struct[name].dtype == object else struct[name], dtype=np.float64)
    except (KeyError, ValueError, IndexError, TypeError):
        raise ConvertInputError(f"{path}: {where} has no numeric field {name!r}") from None


def _camera(struct, name: str, size: tuple[int, int] | None, path: Path) -> tuple[Camera, bool]:
    where = f"params for {name}"
    K = _field(struct, "K", path, where)
    r = _field(struct, "r", path, where)
    t = _field(struct, "t", path, where).ravel()
    radial = _field(struct, "RDistort", path, where).ravel()
    tangential = _field(struct, "TDistort", path, where).ravel()
    if K.shape != (3, 3) or r.shape != (3, 3) or t.size != 3 or radial.size not in (2, 3) or tangential.size != 2:
        raise ConvertInputError(
            f"{path}: {where}: K {K.shape}, r {r.shape}, t {t.size}, RDistort {radial.size}, TDistort "
            f"{tangential.size} values (expected 3x3, 3x3, 3, 2 or 3, 2)"
        )
    matrix = K.T.copy()
    matrix[0, 2] -= MATLAB_ORIGIN
    matrix[1, 2] -= MATLAB_ORIGIN
    k3 = radial[2] if radial.size == 3 else 0.0
    dist = np.array([radial[0], radial[1], tangential[0], tangential[1], k3])
    # lazy: OpenCV; `bench smooth` imports the convert package and never loads OpenCV
    import cv2

    rvec = cv2.Rodrigues(r.T.copy())[0].ravel()
    guessed = size is None
    if guessed:
        size = (int(round(2 * (matrix[0, 2] + 0.5))), int(round(2 * (matrix[1, 2] + 0.5))))
    try:
        camera = Camera(name=name, size=size, matrix=matrix, dist=dist, rvec=rvec, tvec=t)
    except ValueError as err:
        raise ConvertInputError(f"{path}: {where}: {err}") from None
    return camera, guessed


def read_dannce(path: Path, keypoints: list[str] | None = None, image_size: tuple[int, int] | None = None) -> Session:
    """Read a ``label3d_dannce.mat`` into a `Session` with its rig, 2D labels and 3D labels (see the module
    docstring). ``keypoints`` names the keypoints (the file does not); by default ``kp01`` …"""
    try:
        m = scipy.io.loadmat(str(path))
    except (ValueError, OSError, NotImplementedError, TypeError) as err:
        raise ConvertInputError(f"{path}: not a MATLAB .mat file scipy can read ({err})") from None
    names = [_text(n) for n in np.asarray(m.get("camnames", np.empty(0)), dtype=object).ravel()]
    params = _cell(m, "params", path)
    label_data = _cell(m, "labelData", path)
    if not names:
        names = [f"Camera{i + 1}" for i in range(len(params))]
    if not (len(names) == len(params) == len(label_data)):
        raise ConvertInputError(
            f"{path}: {len(names)} camnames, {len(params)} params and {len(label_data)} labelData entries"
        )
    cameras, guessed = zip(*(_camera(p, n, image_size, path) for p, n in zip(params, names)))
    first = label_data[0]
    frames = _field(first, "data_frame", path, f"labelData for {names[0]}").ravel().astype(np.int64)
    xyz = _field(first, "data_3d", path, f"labelData for {names[0]}")
    if xyz.ndim != 2 or xyz.shape[1] % 3 or xyz.shape[0] != frames.size:
        raise ConvertInputError(f"{path}: data_3d is {xyz.shape} for {frames.size} frames (expected frames x 3K)")
    K = xyz.shape[1] // 3
    keypoints = list(keypoints) if keypoints else [f"kp{k + 1:02d}" for k in range(K)]
    if len(keypoints) != K:
        raise ConvertInputError(f"{path}: keypoints= names {len(keypoints)} keypoints but the file has {K}")
    order = np.argsort(frames, kind="stable")
    labels = {}
    for name, entry in zip(names, label_data):
        where = f"labelData for {name}"
        if not np.array_equal(_field(entry, "data_frame", path, where).ravel().astype(np.int64), frames):
            raise ConvertInputError(f"{path}: {where}: data_frame differs from {names[0]}'s; the rows would not match")
        uv = _field(entry, "data_2d", path, where)
        if uv.shape != (frames.size, 2 * K):
            raise ConvertInputError(f"{path}: {where}: data_2d is {uv.shape}, expected {(frames.size, 2 * K)}")
        labels[name] = ViewTable(xy=uv.reshape(-1, K, 2)[order] - MATLAB_ORIGIN)
    rig = CameraRig(tuple(cameras), {"source": "label3d_dannce.mat", "pixel_origin": "opencv (MATLAB's minus 1)"})
    session = Session(
        name=path.parent.name or path.stem,
        views=names,
        keypoints=keypoints,
        frames=frames[order].tolist(),
        labels=labels,
        rig=rig,
        points3d=xyz.reshape(-1, K, 3)[order],
    )
    session.taken.append(f"{len(names)} cameras, {frames.size} labeled frames, {K} keypoints, 2D and 3D labels")
    if any(guessed):
        sizes = sorted({c.size for c in cameras})
        session.dropped.append(
            f"image size not in the file: taken as twice the principal point {sizes}; give image_size=[W,H]"
        )
    for key in ("sync", "com"):
        if key in m:
            session.dropped.append(f"{key!r} (synchronisation / centre-of-mass tracks) not converted")
    return session
