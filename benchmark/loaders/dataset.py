"""`MultiViewDataset`: a plain sequence of `MultiViewSample` (no torch), labels loaded eagerly,
images read lazily on `__getitem__`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from jaxtyping import Bool, Float

from benchmark.loaders.errors import DatasetError, file_error
from methods.contracts import MultiViewSample

if TYPE_CHECKING:
    from methods.geometry import CameraRig

__all__ = ["MultiViewDataset", "read_image_rgb", "mask_out_of_frame", "concat_datasets", "dataset_identity"]


def read_image_rgb(path: Path) -> np.ndarray:
    """Read an image as ``(H, W, 3)`` uint8 RGB (grayscale replicated to 3 channels)."""
    # lazy: OpenCV, only where an image is read; `bench smooth` loads this module and never OpenCV
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise file_error(path, "image missing or unreadable")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def mask_out_of_frame(
    labels: Float[np.ndarray, "*batch keypoints 2"], hw: Float[np.ndarray, "*batch 2"]
) -> Float[np.ndarray, "*batch keypoints 2"]:
    """Set both coordinates to NaN where a label lies outside ``[0, W] x [0, H]``.

    Args:
        labels: ``(*B, K, 2)`` pixel coordinates (x, y).
        hw: ``(*B, 2)`` image (height, width) per leading index.
    """
    labels = np.array(labels, dtype=np.float64)
    hw = np.asarray(hw, dtype=np.float64)[..., None, :]
    x, y = labels[..., 0], labels[..., 1]
    with np.errstate(invalid="ignore"):
        outside = (x < 0) | (y < 0) | (x > hw[..., 1]) | (y > hw[..., 0])
    labels[outside] = np.nan
    return labels


def dataset_identity(
    root: Path, name: str | None, version: int, views: Sequence[str], keypoints: Sequence[str]
) -> dict[str, Any]:
    """The `MultiViewDataset` fields that name a loaded dataset and its axes, the same for its rows and its
    fixed test set: ``name`` (the folder's name when None or empty), ``version``, ``root``, ``view_names`` and
    ``keypoint_names``."""
    return dict(name=name or root.name, version=version, root=root, view_names=views, keypoint_names=keypoints)


class MultiViewDataset(Sequence):
    """Labeled multi-view frames of one dataset.

    Attributes:
        name, version: dataset name and data version (the split depends on both).
        root: dataset folder.
        view_names: V view names (the views axis order).
        keypoint_names: K keypoint names.
        frame_ids: N frame ids (image path with the view name removed), unique.
        labels: ``(N, V, K, 2)`` float64 pixel labels, NaN = unlabeled or out of frame.
        visible: ``(N, V, K)`` bool or None.
        points3d: ``(N, K, 3)`` ground-truth 3D (synthetic data) or None.
        bboxes: ``(N, V, 4)`` crop boxes ``(x, y, h, w)`` in full-frame pixels, or None.
        image_paths: ``N x V`` absolute image paths.
        image_hw: ``(N, V, 2)`` int image (height, width) of every view image.
        sessions: N session names ("" where the layout has none).
        videos: ``{session: {view: path}}`` (for fused videos each view maps to the same file and
            ``view_crops`` says where the view sits in the frame).
        view_crops: per view ``(y0, y1, x0, x1)`` pixel window cut from the image file, or None.
        test: the fixed test set (``CollectedData_<view>_new.csv`` rows) as a dataset, or None.
        meta: the dataset config's other fields (fps, latent_dim, image_size, split, ...).
    """

    def __init__(
        self,
        *,
        name: str,
        root: Path,
        view_names: Sequence[str],
        keypoint_names: Sequence[str],
        frame_ids: Sequence[str],
        labels: Float[np.ndarray, "frames views keypoints 2"],
        image_paths: Sequence[Sequence[Path]],
        image_hw: np.ndarray,
        version: int = 0,
        visible: Bool[np.ndarray, "frames views keypoints"] | None = None,
        points3d: Float[np.ndarray, "frames keypoints 3"] | None = None,
        bboxes: Float[np.ndarray, "frames views 4"] | None = None,
        sessions: Sequence[str] | None = None,
        rigs: CameraRig | Mapping[str, CameraRig] | None = None,
        videos: Mapping[str, Mapping[str, Path]] | None = None,
        view_crops: Sequence[tuple[int, int, int, int]] | None = None,
        test: MultiViewDataset | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        self.name, self.version, self.root = str(name), int(version), Path(root)
        self.view_names, self.keypoint_names = list(view_names), list(keypoint_names)
        self.frame_ids = list(frame_ids)
        n, v, k = len(self.frame_ids), len(self.view_names), len(self.keypoint_names)
        self.labels = np.asarray(labels, dtype=np.float64)
        self.image_paths = [[Path(p) for p in row] for row in image_paths]
        self.image_hw = np.asarray(image_hw, dtype=np.int64).reshape(n, v, 2)
        self.visible = None if visible is None else np.asarray(visible, dtype=bool)
        self.points3d = None if points3d is None else np.asarray(points3d, dtype=np.float64)
        self.bboxes = None if bboxes is None else np.asarray(bboxes, dtype=np.float64)
        self.sessions = [""] * n if sessions is None else [str(s) for s in sessions]
        self.videos = {s: dict(d) for s, d in (videos or {}).items()}
        self.view_crops = None if view_crops is None else [tuple(int(c) for c in w) for w in view_crops]
        self.test, self.meta = test, dict(meta or {})
        if rigs is None or isinstance(rigs, Mapping):
            self._shared_rig, self._rigs = None, dict(rigs or {})
        else:
            self._shared_rig, self._rigs = rigs, {}
        for what, arr, shape in (
            ("labels", self.labels, (n, v, k, 2)),
            ("visible", self.visible, (n, v, k)),
            ("points3d", self.points3d, (n, k, 3)),
            ("bboxes", self.bboxes, (n, v, 4)),
        ):
            if arr is not None and arr.shape != shape:
                raise DatasetError(f"{self.root}: {what} has shape {arr.shape}, expected {shape}")
        if len(self.image_paths) != n or any(len(r) != v for r in self.image_paths):
            raise DatasetError(f"{self.root}: image_paths must be {n} rows of {v} paths")
        if len(self.sessions) != n:
            raise DatasetError(f"{self.root}: {len(self.sessions)} sessions for {n} frames")
        if self.view_crops is not None and len(self.view_crops) != v:
            raise DatasetError(f"{self.root}: {len(self.view_crops)} view crops for {v} views")
        if len(set(self.frame_ids)) != n:
            dup = sorted({f for f in self.frame_ids if self.frame_ids.count(f) > 1})[:3]
            raise DatasetError(f"{self.root}: duplicate frame ids {dup}")
        self._row = {f: i for i, f in enumerate(self.frame_ids)}

    # --- sequence protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.frame_ids)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return self.select(range(len(self))[i])
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.name}: index {i} out of range for {len(self)} frames")
        i = int(i) % len(self)
        images = self.load_images(i)
        same = len({im.shape for im in images}) == 1
        return MultiViewSample(
            images=np.stack(images) if same else tuple(images),
            labels=self.labels[i].copy(),
            view_names=tuple(self.view_names),
            keypoint_names=tuple(self.keypoint_names),
            frame_id=self.frame_ids[i],
            visible=None if self.visible is None else self.visible[i].copy(),
            points3d=None if self.points3d is None else self.points3d[i].copy(),
            bboxes=None if self.bboxes is None else self.bboxes[i].copy(),
            session=self.sessions[i],
        )

    def load_images(self, i: int) -> list[np.ndarray]:
        """The V RGB images of row ``i`` (each file read once, view windows cut out)."""
        cache: dict[Path, np.ndarray] = {}
        out = []
        for v, path in enumerate(self.image_paths[i]):
            if path not in cache:
                cache[path] = read_image_rgb(path)
            img = cache[path]
            if self.view_crops is not None:
                y0, y1, x0, x1 = self.view_crops[v]
                img = img[y0:y1, x0:x1]
            out.append(np.ascontiguousarray(img))
        return out

    # --- lookups ---------------------------------------------------------------------------------
    def index_of(self, frame_id: str) -> int:
        """Row of ``frame_id`` (KeyError naming the dataset when absent)."""
        try:
            return self._row[frame_id]
        except KeyError:
            raise KeyError(f"{self.name}: no frame {frame_id!r}") from None

    def select(self, rows: Sequence[int] | Sequence[str]) -> MultiViewDataset:
        """A dataset of the given rows (indices or frame ids), in that order; keeps ``test``."""
        idx = [self.index_of(r) if isinstance(r, str) else int(r) for r in rows]
        pick = lambda a: None if a is None else a[idx]
        return self._with_rows(
            frame_ids=[self.frame_ids[i] for i in idx],
            labels=self.labels[idx],
            image_paths=[self.image_paths[i] for i in idx],
            image_hw=self.image_hw[idx],
            visible=pick(self.visible),
            points3d=pick(self.points3d),
            bboxes=pick(self.bboxes),
            sessions=[self.sessions[i] for i in idx],
            rigs=self._shared_rig if self._shared_rig is not None else self._rigs,
        )

    def _with_rows(self, **rows: Any) -> MultiViewDataset:
        """A dataset with this one's dataset-wide fields (name, version, root, views, keypoints, videos, view
        windows, test set, meta) and the given per-row fields and rigs: what `select` and `concat_datasets`
        make, which change the rows and keep the dataset."""
        return MultiViewDataset(
            name=self.name,
            version=self.version,
            root=self.root,
            view_names=self.view_names,
            keypoint_names=self.keypoint_names,
            videos=self.videos,
            view_crops=self.view_crops,
            test=self.test,
            meta=self.meta,
            **rows,
        )

    # --- calibration -------------------------------------------------------------------------------
    @property
    def calibrated(self) -> bool:
        return self._shared_rig is not None or bool(self._rigs)

    @property
    def shared_rig(self) -> CameraRig | None:
        """The one rig of every session (a ``calibration.toml`` layout); None with per-session rigs or none."""
        return self._shared_rig

    @property
    def rigs(self) -> dict[str, CameraRig]:
        """``{session: rig}`` for every session with frames or videos (empty when uncalibrated)."""
        if self._shared_rig is not None:
            return {s: self._shared_rig for s in sorted({*self.sessions, *self.videos})}
        return dict(self._rigs)

    @property
    def rig(self) -> CameraRig | None:
        """The rig of the dataset: None when uncalibrated.

        Raises:
            DatasetError: with per-session calibrations that differ (use :meth:`rig_for`).
        """
        if self._shared_rig is not None:
            return self._shared_rig
        if not self._rigs:
            return None
        if len(self._rigs) == 1:
            return next(iter(self._rigs.values()))
        raise DatasetError(
            f"{self.root}: has one calibration per session ({sorted(self._rigs)}); use rig_for(i) or rigs[session]"
        )

    def rig_for(self, i: int) -> CameraRig | None:
        """The rig of row ``i`` (its session's calibration), None when uncalibrated."""
        if self._shared_rig is not None or not self._rigs:
            return self._shared_rig
        return self._rigs[self.sessions[i]]

    # --- reporting -------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Counts for printing: frames, test frames, views, keypoints, labeled fraction, ..."""
        return {
            "name": self.name,
            "version": self.version,
            "frames": len(self),
            "test_frames": 0 if self.test is None else len(self.test),
            "views": list(self.view_names),
            "keypoints": len(self.keypoint_names),
            "labeled_fraction": float(np.isfinite(self.labels[..., 0]).mean()) if len(self) else 0.0,
            "calibrated": self.calibrated,
            "sessions": sorted(set(self.sessions)),
            "videos": sum(len(v) for v in self.videos.values()),
            "cropped": self.bboxes is not None,
            "has_3d": self.points3d is not None,
        }

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"MultiViewDataset({s['name']!r} v{s['version']}: {s['frames']} frames (+{s['test_frames']} test), "
            f"views {s['views']}, {s['keypoints']} keypoints, calibrated={s['calibrated']})"
        )


def concat_datasets(first: MultiViewDataset, extra: MultiViewDataset) -> MultiViewDataset:
    """``first``'s rows followed by ``extra``'s (e.g. ground-truth training frames plus pseudo-labels).

    The result keeps ``first``'s name, version, root, videos, test set and meta. Both must have the
    same views and keypoints and both be cropped or both not; a calibrated ``first`` needs a calibrated
    ``extra`` with the same camera names. Arrays only one side has (``points3d``; ``visible``, taken as
    "labeled" on the other side) follow that rule: 3D where both have it, else None.
    """
    name = f"{first.name} + {extra.name}"
    if extra.view_names != first.view_names or extra.keypoint_names != first.keypoint_names:
        raise DatasetError(
            f"{name}: views/keypoints differ ({extra.root}: {extra.view_names}, "
            f"{len(extra.keypoint_names)} keypoints; {first.root}: {first.view_names}, "
            f"{len(first.keypoint_names)} keypoints)"
        )
    if first.view_crops != extra.view_crops:
        raise DatasetError(
            f"{name}: the datasets cut their views from the image files differently "
            f"(view_crops {first.view_crops} vs {extra.view_crops}); write both with one image per view"
        )
    if (first.bboxes is None) != (extra.bboxes is None):
        raise DatasetError(f"{name}: one dataset is cropped (bboxes_<view>.csv) and the other is not")
    if first.calibrated != extra.calibrated:
        raise DatasetError(f"{name}: {first.root if first.calibrated else extra.root} is calibrated, the other is not")
    both = lambda a, b: None if a is None or b is None else np.concatenate([a, b])

    def seen(ds):
        return ds.visible if ds.visible is not None else np.isfinite(ds.labels[..., 0])

    rigs = None
    if first.calibrated:
        for ds in (first, extra):
            for rig in ds.rigs.values():
                missing = [v for v in first.view_names if v not in rig.names]
                if missing:
                    raise DatasetError(f"{ds.root}: calibration has no cameras {missing}")
        rigs = {**{s: r for s, r in extra.rigs.items()}, **first.rigs}
        if first._shared_rig is not None and extra._shared_rig is not None:
            rigs = first._shared_rig
    return first._with_rows(
        frame_ids=[*first.frame_ids, *extra.frame_ids],
        labels=np.concatenate([first.labels, extra.labels]),
        image_paths=[*first.image_paths, *extra.image_paths],
        image_hw=np.concatenate([first.image_hw, extra.image_hw]),
        visible=None if first.visible is None and extra.visible is None else np.concatenate([seen(first), seen(extra)]),
        points3d=both(first.points3d, extra.points3d),
        bboxes=both(first.bboxes, extra.bboxes),
        sessions=[*first.sessions, *extra.sessions],
        rigs=rigs,
    )
