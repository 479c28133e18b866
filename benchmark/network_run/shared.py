"""What every network run of the harness shares: where its folder is, the dataset it loads (generated when
a synthetic one is missing), its seeded split, its network input size and labels in the frame its
predictions are written in. `bench train`, the top-down detector and the ablation runners call these."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from benchmark.core.config import to_plain
from benchmark.core.keyed_folder import folder_lock
from benchmark.core.run_layout import network_run_dir
from benchmark.loaders import load_dataset
from benchmark.loaders.paths import resolve_path
from benchmark.loaders.predictions import load_ensemble, run_prediction_files
from benchmark.loaders.splits import split_for_dataset
from methods.contracts import crop_to_full

__all__ = [
    "synthetic_seed",
    "dataset_lock",
    "resolve_image_size",
    "run_dir_for",
    "run_folder_key",
    "BOX_ONLY_DETECTOR_KEYS",
    "run_backbone",
    "HARNESS_BACKBONE_KEYS",
    "model_backbone",
    "backbone_tag",
    "load_or_make_dataset",
    "split_for_run",
    "rigs_of",
    "labels_in_original",
    "MeanPose",
    "mean_pose_of",
    "image_index",
    "load_run_predictions",
]


def resolve_image_size(
    train_cfg: dict, dataset_size: Sequence[int] | None, native_hw: Sequence[int]
) -> tuple[int, int]:
    """Network input ``(H, W)``: ``train.image_size`` if set, else the dataset's ``image_size`` (or the
    images' own size) shrunk to at most ``max_view_pixels`` pixels, each side rounded to ``size_multiple``."""
    if train_cfg.get("image_size"):
        h, w = (int(s) for s in train_cfg["image_size"])
    else:
        h, w = (int(s) for s in (dataset_size or native_hw))
        limit = train_cfg.get("max_view_pixels")
        if limit and h * w > limit:
            scale = (limit / (h * w)) ** 0.5
            h, w = h * scale, w * scale
    m = int(train_cfg.get("size_multiple", 32))
    return (max(m, int(round(h / m)) * m), max(m, int(round(w / m)) * m))


def run_dir_for(cfg: Any, method_name: str, seed: int) -> Path:
    """``<results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/seed<seed>[-pseudo-<digest>]-<folder key>``
    (`benchmark.core.run_layout.network_run_dir`), or ``cfg.run_dir`` when given.

    The readable part says what a person looks for; the folder key (:func:`run_folder_key`) says what made the
    run, so two runs whose configs differ anywhere else (the backbone's pretraining corpus, ``train.lr``, ...)
    never share a folder."""
    if cfg.get("run_dir"):
        return Path(cfg.run_dir)
    backbone = str(run_backbone(cfg)["name"]).replace("/", "_") + backbone_tag(cfg)
    pseudo = cfg.get("pseudo_labels") or {}
    leaf = f"seed{seed}" + (
        f"-pseudo-{pseudo.get('digest') or Path(str(pseudo['root'])).name}" if pseudo.get("root") else ""
    )
    leaf += f"-{run_folder_key(cfg)}"
    return network_run_dir(cfg.results_dir, str(cfg.dataset.name), method_name, backbone, cfg.n_train, leaf)


# detector settings that shape only the video boxes (`benchmark.network_run.topdown`): `bench boxes` varies them over a
# finished run, so they stay out of its folder's name (the run key keeps them on cropped datasets)
BOX_ONLY_DETECTOR_KEYS = ("side", "side_quantile", "side_scale", "center", "rig", "rig_max_offset")


def run_folder_key(cfg: Any) -> str:
    """The config part of a network run's folder name: `benchmark.core.tracking.run_key` of the composed config
    (the seed list and the box-only detector settings left out), 10 hex digits."""
    # lazy: benchmark.core.tracking brings pandas, only for a run folder's key
    from benchmark.core.tracking import run_key

    plain = dict(to_plain(cfg))
    plain.pop("seeds", None)
    detector = dict(plain.get("detector") or {})
    plain["detector"] = {k: v for k, v in detector.items() if k not in BOX_ONLY_DETECTOR_KEYS}
    return run_key(plain)[:10]


# backbone keys the harness reads and the network never sees: allow_in_domain
# (`benchmark.network_run.pretrain.check_in_domain`)
HARNESS_BACKBONE_KEYS = ("allow_in_domain",)


def model_backbone(backbone: Any) -> dict[str, Any]:
    """A backbone config node as the network takes it: plain, without :data:`HARNESS_BACKBONE_KEYS`."""
    return {k: v for k, v in dict(to_plain(backbone)).items() if k not in HARNESS_BACKBONE_KEYS}


def run_backbone(cfg: Any) -> dict[str, Any]:
    """The backbone config a run of ``cfg`` builds, before its weights are resolved: the backbone group,
    with the name a method fixes (``method.backbone``, e.g. resnet50); `bench pretrain`'s weights apply to
    ViTs only, so any other model asked for them starts from random init
    (`benchmark.network_run.pretrain.resolve_backbone` makes the same choice)."""
    backbone = model_backbone(cfg.backbone)
    method = cfg.get("method") or {}
    backbone.update(dict(to_plain(method.get("backbone") or {})))
    return without_pretrain_for_non_vit(backbone)


def without_pretrain_for_non_vit(backbone: dict[str, Any]) -> dict[str, Any]:
    """``backbone`` with `bench pretrain`'s weights (``weights=bench-pretrain``) dropped, and random init
    asked for, when its model is not a ViT: `bench pretrain` builds ViTs only. Any other backbone is returned
    as it is (a copy)."""
    backbone = dict(backbone)
    if str(backbone.get("weights")) == "bench-pretrain":
        # lazy: methods.networks brings torch and Lightning, only where the answer depends on it
        from methods.networks.backbones import registered_as_vit

        if not registered_as_vit(str(backbone["name"])):
            backbone.update(pretrained=False, weights=None)
    return backbone


def backbone_tag(cfg: Any) -> str:
    """What a run's backbone (:func:`run_backbone`) starts from, as a folder-name suffix: ``-random``
    (``pretrained=false``, or a non-ViT asked for `bench pretrain`'s weights), ``-<weights file stem>``,
    ``-pretrain-<objective>[-leave-target-out]`` for `bench pretrain` weights, ``""`` for the hub."""
    backbone = run_backbone(cfg)
    if not backbone.get("pretrained", True):
        return "-random"
    weights = backbone.get("weights")
    if not weights:
        return ""
    if str(weights) == "bench-pretrain":
        section = cfg.get("pretrain") or {}
        arm = "-leave-target-out" if section.get("leave_out_target") else ""
        return f"-pretrain-{section.get('objective', 'supervised')}{arm}"
    return "-" + Path(str(weights)).stem


def synthetic_seed(dataset_cfg: Any) -> int:
    """The seed a synthetic dataset is generated with: ``dataset.synthetic.seed`` (0 when unset)."""
    return int((dataset_cfg.get("synthetic") or {}).get("seed") or 0)


def load_or_make_dataset(dataset_cfg: Any):
    """Load the dataset; a synthetic one is generated first when it is not on disk, and refused when the one
    on disk was generated from another config or seed (`benchmark.synthetic.record.check_synthetic_dataset`)."""
    # lazy: the synthetic generator brings OpenCV and scipy, only for synthetic datasets
    from benchmark.synthetic.record import check_synthetic_dataset

    if dataset_cfg.get("kind") != "synthetic":
        return load_dataset(dataset_cfg)
    root = resolve_path(dataset_cfg.root)
    if not root.exists():  # generated where the config points, relative to the working directory
        root = Path(str(dataset_cfg.root)).expanduser().absolute()
        with dataset_lock(root):  # one generator at a time; what a killed one left is removed first
            if not root.exists():  # (another process may have made it while we waited)
                # lazy: the synthetic generator brings OpenCV and scipy, only when a dataset is generated
                from benchmark.synthetic import make_dataset

                print(f"[bench train] dataset {dataset_cfg.name!r} not generated yet: generating it under {root}")
                make_dataset(dataset_cfg, root, seed=synthetic_seed(dataset_cfg), progress=True)
    check_synthetic_dataset(dataset_cfg, root, synthetic_seed(dataset_cfg))
    return load_dataset(dataset_cfg)


@contextlib.contextmanager
def dataset_lock(root: Path) -> Iterator[None]:
    """Hold ``<parent>/.<name>.lock`` while a synthetic dataset is generated (or found), and remove the
    orphan ``.<name>.tmp-*`` folders a killed generation left behind (`benchmark.core.keyed_folder.folder_lock`)."""

    def said(orphan: Path) -> None:
        print(f"[bench train] removed {orphan}, left by an interrupted dataset generation", flush=True)

    with folder_lock(root, on_orphan=said):
        yield


def split_for_run(ds, cfg: Any, seed: int, n_train: Any):
    """The seeded split of a run. ``n_train`` larger than the split holds is an error (`DatasetError`, naming
    both counts), never a silent clip: ask for ``n_train=all`` to take every training frame."""
    return split_for_dataset(ds, cfg.dataset, seed, n_train)


def rigs_of(ds) -> list | None:
    """One rig per sample (its session's calibration, the dataset's views), None when uncalibrated."""
    if not ds.calibrated:
        return None
    return [ds.rig_for(i).subset(ds.view_names) for i in range(len(ds))]


def labels_in_original(ds) -> np.ndarray:
    """Labels ``(N, V, K, 2)`` in the frame predictions are written in (full frame for crops)."""
    if ds.bboxes is None:
        return ds.labels
    return crop_to_full(ds.labels, ds.bboxes[:, :, None, :], ds.image_hw[:, :, None, :])


class MeanPose(NamedTuple):
    """The trivial baseline every network result is read beside: the training labels' per-view, per-keypoint
    mean pose, predicted for every frame. On a cropped dataset (labeled crops with their boxes) the network
    is given each frame's box, so the baseline is given it too: the mean position as a fraction of the box,
    placed in each frame's own box. A full-frame mean there would be beaten by the box alone, and the ratio to it
    would say nothing about the pose."""

    mean: np.ndarray  # (V, K, 2): full-frame pixels, or (x / W, y / H) in the crop when in_box
    in_box: bool

    def predict(self, ds) -> np.ndarray:
        """``(N, V, K, 2)`` for the frames of ``ds``, in the frame its predictions are written in."""
        return self.for_frames(len(ds.labels), ds.bboxes)

    def for_frames(self, n_frames: int, boxes: np.ndarray | None = None) -> np.ndarray:
        """``(N, V, K, 2)`` for ``n_frames`` frames: the mean itself, or, when ``in_box``, placed in each frame's
        box (``boxes`` ``(>= N, V, 4)`` ``(x, y, h, w)`` in full-frame pixels: labeled frames' or video frames')."""
        if not self.in_box:
            return np.broadcast_to(self.mean, (n_frames, *self.mean.shape))
        if boxes is None:
            raise ValueError("the mean pose of a cropped dataset needs each frame's box")
        box = np.asarray(boxes, float)[:n_frames, :, None, :]
        frac = self.mean
        return np.stack([box[..., 0] + frac[..., 0] * box[..., 3], box[..., 1] + frac[..., 1] * box[..., 2]], -1)


def mean_pose_of(train) -> MeanPose:
    """The :class:`MeanPose` of a training split (NaN labels left out)."""
    # lazy: benchmark.evaluation brings pandas and scipy, only for the mean pose
    from benchmark.evaluation.entries import mean_pose

    if train.bboxes is None:
        return MeanPose(mean_pose(train.labels), False)
    size = np.asarray(train.image_hw, float)[:, :, None, ::-1]  # (N, V, 1, (W, H))
    return MeanPose(mean_pose(np.asarray(train.labels, float) / size), True)


def image_index(ds, view: int) -> list[str]:
    """Row names of a view's prediction CSV: image paths relative to the dataset root."""
    out = []
    for row in ds.image_paths:
        p = Path(row[view])
        try:
            out.append(p.relative_to(ds.root).as_posix())
        except ValueError:
            out.append(p.as_posix())
    return out


def load_run_predictions(
    run_dirs: Sequence[str | Path], part: str, views: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Stack the predictions of M run folders: ``(M, T, V, K, 2)`` coordinates, ``(M, T, V, K)`` likelihoods.

    Args:
        run_dirs: one run folder per ensemble member.
        part: ``train`` | ``val`` | ``test`` | ``video_<session>``.
        views: the view order.
    """
    xy, likelihood, _, _ = load_ensemble(run_prediction_files(run_dirs, part, views), views, rows_by_view=True)
    return xy, likelihood
