"""The training options of `methods.networks` (`TrainOptions`): the one definition of the ``train:`` section.

Free of torch, so the harness's config schema (`benchmark.core.schema.TrainSection`) is made from these
fields and their defaults without loading the networks (`bench smooth` never loads torch).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from methods.errors import BenchUserError

__all__ = ["TrainOptions", "TrainOptionsError", "check_workers"]


class TrainOptionsError(BenchUserError, ValueError):
    """A training option that does not exist or holds a value it cannot take."""


def check_workers(workers: Any) -> Any:
    """``train.num_workers`` as given, after refusing anything but a whole number >= 0 or ``auto``
    (`methods.networks.training.resolve_workers` resolves ``auto``)."""
    if workers == "auto":
        return workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise TrainOptionsError(f"train.num_workers: {workers!r} must be a whole number >= 0 or auto")
    return workers


@dataclass
class TrainOptions:
    """How long and on what (the profile's numbers).

    Attributes:
        iterations: optimizer steps (the paper: 5000); the schedule and curricula scale with it.
        batch_size: instances per batch (each instance = all its views; the paper: 8).
        val_every: validate every this many iterations.
        image_size: network input ``(H, W)`` for every view.
        head_channels, heatmap_stride, heatmap_sigma: head width, heatmap stride, target width (cells).
        heatmap_logit_scale: the head's fixed factor on its logits (see `HeatmapHead`).
        heatmap_decode_window: the soft argmax's window radius in heatmap cells (`heads.soft_argmax`); None:
            the whole map (the paper's rule).
        accelerator: ``auto`` | ``cpu`` | ``cuda``; precision ``auto`` = mixed on CUDA, fp32 on CPU.
        num_workers: data loader worker processes, or ``auto`` (`resolve_workers`). On CPU with workers the
            geometric and photometric augmentation run in them (`augment.LoaderAugment`), drawn from the workers'
            seeded generators: the same seed and worker count train the same network, a different worker count
            (so ``auto`` on a host with other cores) draws other augmentations (the run key leaves the count
            out, as it does the device).
        progress: show Lightning's progress bar.
        lr: Adam learning rate.
        lr_milestones: where the learning rate halves, as fractions of ``iterations`` (the paper: 2000, 3000
            and 4000 of 5000); empty: constant.
        devices, strategy: Lightning's; with ``strategy="ddp"`` one training spans several GPUs.
    """

    iterations: int = 5000
    batch_size: int = 8
    val_every: int = 250
    image_size: tuple[int, int] = (256, 256)
    head_channels: int = 256
    heatmap_stride: int = 4
    heatmap_sigma: float = 1.25
    heatmap_logit_scale: float = 10.0
    heatmap_decode_window: int | None = 2
    accelerator: str = "auto"
    precision: str = "auto"
    num_workers: int | str = 0
    progress: bool = True
    lr: float = 1e-3
    lr_milestones: tuple[float, ...] = (0.4, 0.6, 0.8)
    devices: int | str = 1
    strategy: str = "auto"

    @classmethod
    def from_config(cls, cfg: Any) -> TrainOptions:
        """From a mapping of these fields; ``image_size`` None keeps the default.

        Raises:
            TrainOptionsError: a key that is not a field (a misspelt option is never dropped silently), or a
                value the option cannot take.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(dict(cfg)) - names)
        if unknown:
            raise TrainOptionsError(f"unknown training options {unknown}; known: {sorted(names)}")
        values = dict(cfg)
        if values.get("image_size") is None:
            values.pop("image_size", None)
        else:
            values["image_size"] = tuple(int(s) for s in values["image_size"])
        if "lr_milestones" in values:
            values["lr_milestones"] = tuple(float(f) for f in values["lr_milestones"] or ())
            if any(not 0.0 < f < 1.0 for f in values["lr_milestones"]):
                milestones = list(values["lr_milestones"])
                raise TrainOptionsError(f"train.lr_milestones: {milestones} must lie strictly between 0 and 1")
        check_workers(values.get("num_workers", 0))
        window = values.get("heatmap_decode_window")
        if window is not None and (not isinstance(window, int) or window < 0):
            raise TrainOptionsError(f"train.heatmap_decode_window: {window!r} must be null or a whole number >= 0")
        return cls(**values)
