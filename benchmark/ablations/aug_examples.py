"""The Appendix panel "example 3D augmentations" (issue 16): one labeled training instance of the ablation's
calibrated dataset as the network sees it, and ``n`` draws of the 3D augmentation of `mvt_3d` (scale and
translate the triangulated pose, reproject, warp each view), every view, with the labels.

Written beside the ablation's tables (``aug_examples.npz``: ``images (1 + n, V, H, W, 3)`` uint8;
``aug_examples.csv``: ``example, view, keypoint, x, y`` in network pixels, example 0 the original) so
`figures/aug_examples.py` only draws them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from benchmark.ablations.request import AblationRequest
from benchmark.core.config import compose, to_plain
from methods.fsutil import atomic_save_npz, atomic_write_text

__all__ = ["augmentation_examples", "write_examples"]


def augmentation_examples(samples, image_size, rig, spec, n: int = 2, seed: int = 0):
    """``(images (1 + n, V, H, W, 3), keypoints (1 + n, V, K, 2))``: the first sample as the network sees it,
    then ``n`` 3D augmentations of it (`methods.networks.data.PoseDataset`, seeded by ``seed``)."""
    # lazy: methods.networks brings Lightning and OpenCV, only to draw the examples
    from methods.networks.data import PoseDataset

    plain = PoseDataset(samples[:1], image_size, rigs=rig)
    augmented = PoseDataset(samples[:1], image_size, rigs=rig, augment_3d=spec)
    torch.manual_seed(seed)
    items = [plain[0]] + [augmented[0] for _ in range(n)]
    images = np.stack([it["images"].numpy().transpose(0, 2, 3, 1) for it in items])
    keypoints = np.stack([it["keypoints"].numpy() for it in items])
    return images, keypoints


def write_examples(req: AblationRequest, tables_dir: Path, n: int = 2, seed: int = 0) -> list[Path]:
    """Write the examples of the ablation's dataset under ``tables_dir`` (nothing on uncalibrated data)."""
    # lazy: Hydra, the loaders and methods.networks (Lightning, OpenCV), only to write examples
    from hydra.utils import instantiate

    from benchmark.network_run.shared import load_or_make_dataset, resolve_image_size
    from methods.networks.method import Augment3DSpec

    ds = load_or_make_dataset(req.dataset)
    if not ds.calibrated or not len(ds):
        return []
    train_cfg = compose("train", ["method=mvt_3d", f"dataset={req.dataset.name}", *_profile(req)])
    method = instantiate(train_cfg.method, _convert_="all")
    spec = method.augment_3d if isinstance(method.augment_3d, Augment3DSpec) else Augment3DSpec()
    samples = [ds[0]]
    size = resolve_image_size(dict(to_plain(train_cfg.train)), req.dataset.get("image_size"), ds[0].image_hw[0])
    rig = ds.rig_for(0).subset(ds.view_names)
    images, keypoints = augmentation_examples(samples, size, rig, spec, n, seed)
    e, v, k = np.meshgrid(np.arange(len(images)), np.arange(images.shape[1]), np.arange(keypoints.shape[2]),
                          indexing="ij")  # fmt: skip
    table = pd.DataFrame(
        {
            "dataset": ds.name,
            "example": e.ravel(),
            "view": np.asarray(ds.view_names)[v.ravel()],
            "keypoint": np.asarray(ds.keypoint_names)[k.ravel()],
            "x": keypoints[..., 0].ravel(),
            "y": keypoints[..., 1].ravel(),
        }
    )
    tables_dir = Path(tables_dir)
    npz, csv = tables_dir / "aug_examples.npz", tables_dir / "aug_examples.csv"
    atomic_save_npz(npz, images=images)
    atomic_write_text(csv, table.to_csv(index=False))
    return [npz, csv]


def _profile(req: AblationRequest) -> list[str]:
    return [f"profile={req.profile_name}"] if req.profile_name else []
