"""Train one network with Lightning; load a checkpoint back.

`train_network` takes plain inputs (samples, rigs, specs) so it runs without the harness: the harness
(`benchmark/network_run/train.py`) turns datasets and configs into these. CPU and CUDA; mixed precision on CUDA
(bf16 where supported, else fp16); deterministic on CPU for a fixed seed (seeded split, model init,
augmentation draws and data order); a progress bar; validation every ``val_every`` iterations and the
best ``val/loss`` checkpoint kept (``best.ckpt``) beside the last (``last.ckpt``); training curves in
``metrics.csv`` (Lightning's CSV logger).
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger

from methods.contracts import MultiViewSample
from methods.errors import BenchUserError
from methods.geometry import CameraRig
from methods.network_options import TrainOptions, TrainOptionsError, check_workers
from methods.networks.augment import LoaderAugment
from methods.networks.data import PoseDataset
from methods.networks.method import RECIPE_ITERATIONS, MethodSpec
from methods.networks.model import NetworkSpec
from methods.networks.module import PoseModule, Schedule

__all__ = [
    "TrainOptions",
    "TrainOptionsError",
    "TrainResult",
    "train_network",
    "load_module",
    "make_loader",
    "train_loader",
    "resolve_workers",
    "resolve_precision",
    "uses_cuda",
    "CalibrationRequired",
    "DDP_JOB_ENV",
    "ddp_child_job",
    "run_ddp_child",
]

# Lightning's `strategy="ddp"` starts ranks 1..N-1 by re-running the command line (its subprocess launcher)
# with LOCAL_RANK set. `train_network` writes its inputs to a file named by this variable before `fit`, and
# a command that starts as such a rank (`ddp_child_job`) runs only this training (`run_ddp_child`).
DDP_JOB_ENV = "MVPOSE_DDP_JOB"


class CalibrationRequired(BenchUserError, ValueError):
    """A 3D method was asked to train on an uncalibrated dataset."""


class TrainResult(NamedTuple):
    best_checkpoint: Path
    last_checkpoint: Path
    metrics_csv: Path | None
    seconds: float
    steps: int
    module: PoseModule | None = None  # the trained module in memory, at its last state (= last.ckpt)


def uses_cuda(accelerator: str) -> bool:
    """Whether Lightning's ``accelerator`` (``cuda``, its alias ``gpu``, or ``auto`` with a GPU present) trains on
    CUDA."""
    return accelerator in ("cuda", "gpu") or (accelerator == "auto" and torch.cuda.is_available())


def resolve_precision(precision: str, accelerator: str) -> str:
    if precision != "auto":
        return precision
    if uses_cuda(accelerator):
        return "bf16-mixed" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "16-mixed"
    return "32-true"


def resolve_workers(workers: int | str, accelerator: str = "auto") -> int:
    """Loader worker processes: an integer as given; ``auto``: on CUDA up to 4 beside the main process, on
    CPU the cores torch's compute threads leave free (up to 4), so loading never competes with the step
    (2 cores and torch's default 2 threads: 0; `bench perf` at 1 thread: 1)."""
    if workers != "auto":
        return check_workers(workers)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    free = cores - 1 if uses_cuda(accelerator) else cores - torch.get_num_threads()
    return max(0, min(4, free))


def train_loader(
    dataset: PoseDataset, method: MethodSpec, options: TrainOptions, seed: int
) -> torch.utils.data.DataLoader:
    """The training loader of ``method`` (scaled and resolved for the data): `resolve_workers` workers, which
    on CPU also do the method's geometric and photometric augmentation (`augment.LoaderAugment`)."""
    workers = resolve_workers(options.num_workers, options.accelerator)
    collate = None
    if workers > 0 and not uses_cuda(options.accelerator):
        collate = LoaderAugment(method.geometric_augment, method.photometric_augment)
    return make_loader(dataset, options.batch_size, True, workers, seed, collate)


def make_loader(
    dataset: PoseDataset,
    batch_size: int,
    shuffle: bool,
    workers: int,
    seed: int,
    collate: Callable[[list], Any] | None = None,
) -> torch.utils.data.DataLoader:
    """The data loader `train_network` uses, seeded so the data order is reproducible.

    Args:
        dataset: the instances to batch.
        batch_size: instances per batch, capped at ``len(dataset)`` so a tiny set still gives one batch.
        shuffle: shuffle each epoch (training); a shuffled loader also drops a last partial batch when the set
            holds more than one batch, so every training step sees a full batch.
        workers: loader worker processes (kept alive between epochs when > 0).
        seed: seeds the shuffling generator.
        collate: the loader's ``collate_fn`` (None: torch's default).

    Returns:
        A ``torch.utils.data.DataLoader`` (pinned memory when CUDA is available).
    """
    generator = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=min(batch_size, max(1, len(dataset))),
        shuffle=shuffle,
        num_workers=workers,
        persistent_workers=workers > 0,
        drop_last=shuffle and len(dataset) > batch_size,
        generator=generator,
        pin_memory=torch.cuda.is_available(),
        collate_fn=collate,
    )


def schedule_for(options: TrainOptions) -> Schedule:
    """The optimization schedule of ``options``: the paper's recipe (halvings, backbone freeze) scaled to
    ``options.iterations``, with the halvings at ``options.lr_milestones``."""
    milestones = [round(f * RECIPE_ITERATIONS) for f in options.lr_milestones]
    schedule = Schedule(lr=options.lr, milestones=milestones, heatmap_sigma=options.heatmap_sigma)
    return schedule.scaled(options.iterations)


class StepReport(L.Callback):
    """Calls ``hook(step, iterations, seconds)`` on rank zero every ``every`` optimizer steps and at the last."""

    def __init__(self, hook: Callable[[int, int, float], None], every: int):
        self.hook, self.every, self.start = hook, max(1, int(every)), None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self.start is None:
            self.start = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        step, total = int(trainer.global_step), int(trainer.max_steps)
        if trainer.is_global_zero and self.start is not None and (step % self.every == 0 or step == total):
            self.hook(step, total, time.perf_counter() - self.start)


def train_network(
    method: MethodSpec,
    backbone: dict[str, Any],
    options: TrainOptions,
    train_samples: Sequence[MultiViewSample],
    val_samples: Sequence[MultiViewSample],
    out_dir: str | Path,
    *,
    seed: int = 0,
    rigs_train: CameraRig | Sequence[CameraRig | None] | None = None,
    rigs_val: CameraRig | Sequence[CameraRig | None] | None = None,
    on_step: Callable[[int, int, float], None] | None = None,
) -> TrainResult:
    """Train ``method`` on the samples and keep the best validation checkpoint.

    Args:
        method: the method (unscaled: curricula at the paper's 5000-iteration recipe).
        backbone: backbone config (``name``, ``pretrained``, ``weights``, ``kwargs``).
        options: iterations, batch, image size, device (see :class:`TrainOptions`).
        train_samples, val_samples: MultiViewSample sequences (labels in view pixels).
        out_dir: where ``best.ckpt``, ``last.ckpt`` and ``metrics.csv`` go.
        seed: seeds model init, augmentation and data order.
        rigs_train, rigs_val: calibration (one rig or one per sample); required by 3D methods.
        on_step: called on rank zero as ``on_step(step, iterations, seconds)`` every ``val_every`` steps and at
            the last one (``seconds``: since the first step began), so a caller can report progress.

    Raises:
        CalibrationRequired: a method with 3D augmentation or 3D loss on an uncalibrated dataset.
    """
    if method.needs_calibration and rigs_train is None:
        raise CalibrationRequired(
            f"method {method.name!r} uses 3D augmentation / 3D loss and needs camera calibration, but the dataset "
            f"is uncalibrated; use an uncalibrated method (svt, mvt, mvt_patchmask, mvt_viewmask, resnet50)"
        )
    if len(train_samples) == 0:
        raise ValueError("train_network: no training samples")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    L.seed_everything(seed, workers=True, verbose=False)
    schedule = schedule_for(options)
    scaled = method.scaled(options.iterations).for_data(calibrated=rigs_train is not None)
    network = _network_spec(method, backbone, options, train_samples[0])
    module = PoseModule(network.to_dict(), scaled.to_dict(), dataclasses.asdict(schedule))
    aug3d = scaled.augment_3d if rigs_train is not None else None
    train_set = PoseDataset(train_samples, options.image_size, rigs_train, augment_3d=aug3d)
    val_set = PoseDataset(val_samples, options.image_size, rigs_val) if len(val_samples) else None
    has_val = val_set is not None
    trainer = _trainer(options, out_dir, has_val=has_val, on_step=on_step)
    loaders = dict(train_dataloaders=train_loader(train_set, scaled, options, seed))
    if has_val:
        workers = resolve_workers(options.num_workers, options.accelerator)
        loaders["val_dataloaders"] = make_loader(val_set, options.batch_size, False, workers, seed)
    job = None
    if _relaunches_command(options, trainer):  # the ranks Lightning starts read this call's inputs from a file
        inputs = dict(method=method, backbone=dict(backbone), options=options, train_samples=list(train_samples))
        inputs |= dict(val_samples=list(val_samples), out_dir=str(out_dir), seed=seed)
        job = _write_ddp_job(out_dir, inputs | dict(rigs_train=rigs_train, rigs_val=rigs_val))
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", ".*does not have many workers.*")
            warnings.filterwarnings("ignore", ".*number of training batches.*")
            trainer.fit(module, **loaders)
    finally:
        if job is not None:
            os.environ.pop(DDP_JOB_ENV, None)
            job.unlink(missing_ok=True)
    seconds = time.perf_counter() - start
    last = out_dir / "last.ckpt"
    # the final state, always: Lightning's save_last keeps the state of the last *saved* checkpoint, which at the
    # final validation is not rewritten when that validation did not improve (found with 6-step runs)
    trainer.save_checkpoint(last)
    best = out_dir / "best.ckpt"
    if not best.exists() or not has_val:
        best = last
    metrics = out_dir / "metrics.csv"
    module.eval()
    return TrainResult(best, last, metrics if metrics.exists() else None, seconds, int(trainer.global_step), module)


def _write_ddp_job(out_dir: Path, inputs: dict[str, Any]) -> Path:
    """Save ``train_network``'s inputs for the ranks Lightning starts (`run_ddp_child`) and name the file in
    :data:`DDP_JOB_ENV`, which they inherit."""
    job = out_dir.parent / f".{out_dir.name}.ddp_job.pt"  # beside out_dir: Lightning wants that one empty
    torch.save(inputs, job)
    os.environ[DDP_JOB_ENV] = str(job)
    return job


def _network_spec(method: MethodSpec, backbone: dict[str, Any], options: TrainOptions, first) -> NetworkSpec:
    """The network of ``method`` on ``backbone`` for samples shaped like ``first`` (its views and keypoints)."""
    return NetworkSpec(
        architecture=method.architecture,
        backbone=dict(backbone),
        n_views=len(first.view_names),
        n_keypoints=len(first.keypoint_names),
        image_size=tuple(options.image_size),
        heatmap_stride=options.heatmap_stride,
        head_channels=int(method.head_channels or options.head_channels),
        logit_scale=float(options.heatmap_logit_scale),
        decode_window=None if options.heatmap_decode_window is None else int(options.heatmap_decode_window),
    )


def _trainer(options: TrainOptions, out_dir: Path, *, has_val: bool, on_step) -> L.Trainer:
    """The Lightning trainer: ``options.iterations`` steps, validation every ``val_every`` (when there are
    validation samples) with the best ``val/loss`` kept as ``best.ckpt`` beside ``last.ckpt``, curves in
    ``metrics.csv``, deterministic on CPU, and ``on_step`` told of progress (`StepReport`)."""
    checkpoint = ModelCheckpoint(
        dirpath=out_dir,
        filename="best",
        monitor="val/loss" if has_val else None,
        mode="min",
        save_top_k=1,
        save_last=True,
        enable_version_counter=False,
    )
    accelerator = options.accelerator
    cpu = accelerator == "cpu" or (accelerator == "auto" and not torch.cuda.is_available())
    val_every = max(1, min(options.val_every, options.iterations))
    return L.Trainer(
        max_steps=options.iterations,
        accelerator=accelerator,
        devices=options.devices,
        strategy=options.strategy,
        precision=resolve_precision(options.precision, accelerator),
        deterministic=True if cpu else False,
        callbacks=[checkpoint] + ([StepReport(on_step, val_every)] if on_step is not None else []),
        logger=CSVLogger(str(out_dir), name="", version=""),
        enable_progress_bar=options.progress,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        check_val_every_n_epoch=None if has_val else 1,
        val_check_interval=val_every if has_val else None,
        limit_val_batches=1.0 if has_val else 0,
        log_every_n_steps=max(1, min(50, val_every)),
        benchmark=False,
    )


def _relaunches_command(options: TrainOptions, trainer) -> bool:
    """Whether ``fit`` will start the other ranks by re-running the command line: a DDP strategy started
    by Lightning's subprocess launcher (``ddp``; not ``ddp_fork`` / ``ddp_spawn`` / ``ddp_notebook``), more
    than one process, and this process the launching one."""
    name = str(options.strategy)
    popen = name.startswith("ddp") and not any(m in name for m in ("fork", "spawn", "notebook"))
    return popen and trainer.world_size > 1 and "LOCAL_RANK" not in os.environ


def ddp_child_job() -> Path | None:
    """The job file when this process is a DDP rank > 0 that Lightning started by re-running the command
    (`DDP_JOB_ENV` and ``LOCAL_RANK`` set); None otherwise."""
    job = os.environ.get(DDP_JOB_ENV)
    return Path(job) if job and os.environ.get("LOCAL_RANK", "0") != "0" else None


def run_ddp_child(job: Path) -> None:
    """Run this rank's part of the training the launching process described in ``job`` (the same inputs,
    so the same model, data and schedule; Lightning joins the ranks and rank 0 writes every file)."""
    inputs = torch.load(job, weights_only=False)
    train_network(**inputs)


def load_module(path: str | Path, map_location: str | torch.device = "cpu") -> PoseModule:
    """Rebuild a :class:`PoseModule` from a checkpoint without the network or the original weights file:
    the backbone is built with random init and every weight comes from the checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    ckpt = torch.load(path, map_location=map_location, weights_only=False)
    try:
        hp = dict(ckpt["hyper_parameters"])
        state = ckpt["state_dict"]
    except KeyError as error:
        raise ValueError(f"checkpoint {path} is not a pose network checkpoint (missing {error})") from None
    network = dict(hp["network"])
    network["backbone"] = {**dict(network["backbone"]), "pretrained": False, "weights": None}
    module = PoseModule(network, hp["method"], hp["schedule"])
    module.load_state_dict(state)
    module.eval()
    return module
