"""Network part of `bench perf`: training-step time and inference throughput of SVT, MVT and MVT++
next to the bare timm backbone at the same token count.

Sizes (``SIZES``): the CPU profile (synth-fly: 6 views of 64x64, the profile's small ViT) and the paper's
(ViT-S/16, 2 views of 128x256 and 6 views of 256x256), batch 8 instances. Data are in-memory random
images with labels projected from a ring rig, so the 3D augmentation and 3D loss run for real.

* ``bare joint``: ``timm.create_model(...).forward_features`` + backward + Adam on one image holding all
  V views side by side (one sequence of V*N patch tokens: the MVT's token count);
* ``bare split``: the same on B*V separate views (the SVT's token layout);
* ``svt``, ``mvt``, ``mvt_pp``: full Lightning training steps (data loading, augmentation, masking, 3D
  loss, optimizer) timed between consecutive batch starts after warm-up, masking at its final 50%, with the
  profile's loader: ``num_workers: auto`` gives the cores torch's threads leave free (at 1 thread on 2 cores,
  one worker, which also does the 3D, geometric and photometric augmentation); MVT++ is also timed with all
  of that in the training process (``workers=0``);
* inference: multi-view frames per second of `predict_samples` (eval mode, batch 8).

Step times are the minimum over the timed steps (after warm-up): on a shared machine the minimum is
the estimate least disturbed by other processes.

Entry points: :func:`benchmark_networks` returns rows (dicts); :func:`format_table` prints them;
``python -m benchmark.perf.networks [cpu|paper|all] [threads]`` runs it standalone.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from benchmark.core.config import compose
from benchmark.core.schema import train_options

__all__ = ["SIZES", "benchmark_networks", "format_table", "main"]

PAPER_BACKBONE = {"name": "vit_small_patch16_224.dino", "pretrained": False, "kwargs": {}}
SIZES = {
    "cpu": {"views": 6, "hw": (64, 64), "keypoints": 30, "profile": "cpu"},
    "paper-2x128x256": {"views": 2, "hw": (128, 256), "keypoints": 7, "profile": "paper"},
    "paper-6x256x256": {"views": 6, "hw": (256, 256), "keypoints": 30, "profile": "paper"},
}


def profile_settings(name: str) -> tuple[dict, dict]:
    """``(backbone, train)`` settings of a profile config (``benchmark/conf/profile/<name>.yaml``), the backbone
    at random init: a step costs the same whatever the weights, and timing must not build or fetch any
    (profile=cpu's ``weights: bench-pretrain`` names a file `bench train` makes on first use)."""
    # lazy: OmegaConf, only for a profile's settings
    from omegaconf import OmegaConf

    cfg = compose("train", [f"profile={name}"])
    # lazy: the dataset loaders bring jaxtyping, only for a profile's settings
    from benchmark.network_run.shared import model_backbone

    backbone = {**model_backbone(cfg.backbone), "pretrained": False, "weights": None}
    if name == "paper":
        backbone = {**backbone, **PAPER_BACKBONE}
    return backbone, OmegaConf.to_container(cfg.train, resolve=True)


def synthetic_samples(n: int, views: int, hw: tuple[int, int], keypoints: int, seed: int = 0):
    """Random images with labels projected from a ring rig of ``views`` cameras around the origin."""
    # lazy: OpenCV, and the geometry brings jaxtyping: only to make the samples
    import cv2

    from methods.contracts import MultiViewSample
    from methods.geometry import Camera, CameraRig

    rng = np.random.default_rng(seed)
    h, w = hw
    cams = []
    for v in range(views):
        angle = 2 * np.pi * v / views
        center = 10.0 * np.array([np.cos(angle), np.sin(angle), 0.3])
        forward = -center / np.linalg.norm(center)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        rot = np.stack([right, np.cross(forward, right), forward])
        focal = 2.2 * min(h, w)
        cams.append(
            Camera(
                f"v{v}",
                (w, h),
                [[focal, 0, (w - 1) / 2], [0, focal, (h - 1) / 2], [0, 0, 1]],
                [-0.05, 0.01, 0, 0, 0],
                cv2.Rodrigues(rot)[0].ravel(),
                -rot @ center,
            )
        )
    rig = CameraRig(tuple(cams))
    base = rng.uniform(-1.0, 1.0, size=(keypoints, 3))
    out = []
    for i in range(n):
        pts = base + rng.normal(0, 0.1, size=base.shape) + rng.uniform(-0.3, 0.3, size=3)
        labels = np.swapaxes(rig.project(pts), 0, 1)
        images = rng.integers(0, 255, size=(views, h, w, 3), dtype=np.uint8)
        out.append(
            MultiViewSample(
                images=images,
                labels=labels,
                view_names=tuple(rig.names),
                keypoint_names=tuple(f"k{k}" for k in range(keypoints)),
                frame_id=f"f{i}",
            )
        )
    return out, rig


def _bare(
    backbone: dict, views: int, hw: tuple[int, int], batch: int, joint: bool, *, steps: int, warmup: int
) -> float:
    """Seconds of one bare backbone step (forward, backward, Adam): the minimum over ``steps`` after ``warmup``; the
    ``views`` images side by side as one (``joint``, the MVT's token count) or as separate images (the SVT's)."""
    # lazy: timm (on top of torch), only for the bare-backbone rows
    import timm

    h, w = hw
    kwargs = dict(backbone.get("kwargs") or {})
    model = timm.create_model(
        backbone["name"], pretrained=False, num_classes=0, img_size=(h, w * views) if joint else (h, w), **kwargs
    )
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.rand(batch, 3, h, w * views) if joint else torch.rand(batch * views, 3, h, w)
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        model.forward_features(x).float().mean().backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return float(np.min(times))


class _StepTimer:
    """Lightning callback: wall time between consecutive training-batch starts (includes data loading)."""

    def __init__(self) -> None:
        # lazy: Lightning and torchvision (with torch), only when a training step is timed
        import lightning as L

        class Timer(L.Callback):
            def __init__(self) -> None:
                self.starts: list[float] = []

            def on_train_batch_start(self, trainer, module, batch, batch_idx) -> None:
                self.starts.append(time.perf_counter())

            def on_train_end(self, trainer, module) -> None:
                self.starts.append(time.perf_counter())

        self.callback = Timer()

    def per_step(self, warmup: int) -> float:
        return float(np.min(np.diff(self.callback.starts)[warmup:]))


def train_step_time(
    method_name: str,
    backbone: dict,
    train: dict,
    samples,
    rig,
    hw,
    *,
    batch: int,
    steps: int,
    warmup: int,
    accelerator: str = "auto",
    precision: str | None = None,
    workers: int | None = None,
) -> tuple[float, Any]:
    """``(seconds per step, trained module)``: full Lightning training steps of ``method_name`` on ``samples``
    (the minimum over ``steps`` after ``warmup``), with the profile's loader unless ``workers`` is given."""
    # lazy: Lightning and torchvision (with torch), Hydra and methods.networks, only when a step is timed
    import lightning as L
    from hydra.utils import instantiate

    from methods.networks.data import PoseDataset
    from methods.networks.model import NetworkSpec
    from methods.networks.module import PoseModule, Schedule
    from methods.networks.training import train_loader

    method = instantiate(compose("train", [f"method={method_name}"]).method, _convert_="all")
    iterations = warmup + steps
    # masking at its final ratio from the first step, so the timing includes it
    if method.patch_mask is not None:
        method = dataclasses.replace(method, patch_mask=dataclasses.replace(method.patch_mask, start=0, end=0))
    options = train_options({**train, "image_size": list(hw), "batch_size": batch})
    spec = NetworkSpec(
        method.architecture,
        backbone,
        len(rig),
        len(samples[0].keypoint_names),
        tuple(hw),
        options.heatmap_stride,
        options.head_channels,
    )
    schedule = Schedule(lr=options.lr).scaled(5000)
    schedule.freeze_backbone = 0
    module = PoseModule(spec.to_dict(), method.to_dict(), dataclasses.asdict(schedule))
    dataset = PoseDataset(samples, hw, rig, augment_3d=method.augment_3d)
    timer = _StepTimer()
    with tempfile.TemporaryDirectory() as tmp:
        trainer = L.Trainer(
            max_steps=iterations,
            accelerator=accelerator,
            devices=1,
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            callbacks=[timer.callback],
            default_root_dir=tmp,
            precision=precision or ("bf16-mixed" if torch.cuda.is_available() else "32-true"),
        )
        # the profile's loader (workers, which on CPU also augment), as `bench train` builds it, for the device
        # this timing trains on
        workers = options.num_workers if workers is None else workers
        options = dataclasses.replace(options, accelerator=accelerator, num_workers=workers)
        trainer.fit(module, train_dataloaders=train_loader(dataset, method, options, 0))
    return timer.per_step(warmup), module


def prediction_fps(module, samples, batch: int) -> float:
    # lazy: methods.networks brings Lightning, only when predictions are timed
    from methods.networks.predict import predict_samples

    predict_samples(module, samples[:batch], batch_size=batch)  # warm-up
    start = time.perf_counter()
    predict_samples(module, samples, batch_size=batch)
    return len(samples) / (time.perf_counter() - start)


def benchmark_networks(
    sizes: Sequence[str] = ("cpu",),
    methods: Sequence[str] = ("svt", "mvt", "mvt_pp"),
    batch: int = 8,
    steps: int | None = None,
    warmup: int = 2,
    threads: int | None = None,
    *,
    rounds: int = 2,
    main_process_loading: Sequence[str] = ("mvt_pp",),
) -> list[dict[str, Any]]:
    """Rows ``{size, work, seconds_per_step, fps, ratio}``; ``ratio`` = step time / bare backbone step
    at the method's token layout (joint for MVTs, split for SVT). ``threads`` sets torch's CPU threads
    (1 gives stable numbers on a shared machine; None keeps torch's default).

    Every timing is taken ``rounds`` times in turn (bare backbones, then each method, then again), and each
    row keeps its minimum: on a shared machine a slow spell of tens of seconds otherwise lands on one side of
    a ratio only (single rounds at 1 thread gave MVT++ 1.09x and 1.23x minutes apart). The methods train with
    the profile's loader (`methods.networks.training.train_loader`: on CPU its workers augment);
    ``main_process_loading`` names the methods also timed with the loading and augmentation in the training
    process (``workers=0``), as a row of its own (left out where the profile's loader has no workers)."""
    # lazy: methods.networks brings Lightning, only when the networks are timed
    from methods.networks.training import resolve_workers

    if threads:
        torch.set_num_threads(int(threads))
    rows = []
    for size in sizes:
        s = SIZES[size]
        backbone, train = profile_settings(s["profile"])
        n_steps = steps or (10 if s["profile"] == "cpu" else 2)
        hw, views = tuple(s["hw"]), s["views"]
        samples, rig = synthetic_samples(max(2 * batch, 16), views, hw, s["keypoints"])
        label = f"{views} views {hw[0]}x{hw[1]}, batch {batch}, {backbone['name']} {backbone.get('kwargs') or ''}"
        # the main-process row only where the profile's loader has workers (otherwise it is the same timing)
        profile_workers = resolve_workers(train.get("num_workers", 0), "auto")
        extra = [(name, 0) for name in main_process_loading if name in methods] if profile_workers > 0 else []
        works = [(name, None) for name in methods] + extra
        bare: dict[bool, float] = {}
        timed: dict[tuple[str, int | None], float] = {}
        fps: dict[tuple[str, int | None], float] = {}
        for _ in range(max(1, int(rounds))):
            for joint in (True, False):
                t = _bare(backbone, views, hw, batch, joint, steps=n_steps, warmup=warmup)
                bare[joint] = min(bare.get(joint, math.inf), t)
            for name, workers in works:
                seconds, module = train_step_time(
                    name, backbone, train, samples, rig, hw, batch=batch, steps=n_steps, warmup=warmup, workers=workers
                )
                timed[name, workers] = min(timed.get((name, workers), math.inf), seconds)
                if (name, workers) not in fps:
                    fps[name, workers] = prediction_fps(module, samples, batch)
        for joint, work in ((True, "bare backbone, joint tokens"), (False, "bare backbone, split views")):
            rows.append(
                {"size": size, "work": work, "setup": label, "seconds_per_step": bare[joint], "fps": None, "ratio": 1.0}
            )
        for name, workers in works:
            ref = bare[False] if name in ("svt", "resnet50") else bare[True]
            work = f"{name} training step" + (", loading in the main process" if workers == 0 else "")
            rows.append(
                {
                    "size": size,
                    "work": work,
                    "setup": label,
                    "seconds_per_step": timed[name, workers],
                    "fps": fps[name, workers],
                    "ratio": timed[name, workers] / ref,
                }
            )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [f"{'size':<16} {'work':<30} {'s/step':>9} {'fps':>8} {'x bare':>7}  setup"]
    for r in rows:
        fps = "" if r["fps"] is None else f"{r['fps']:.1f}"
        lines.append(
            f"{r['size']:<16} {r['work']:<30} {r['seconds_per_step']:>9.4f} {fps:>8} {r['ratio']:>7.2f}  {r['setup']}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    args = list(sys.argv[1:] if argv is None else argv)
    which = args[0] if args else "cpu"
    threads = int(args[1]) if len(args) > 1 else None
    sizes = list(SIZES) if which == "all" else [k for k in SIZES if k.startswith(which)]
    if not sizes:
        raise SystemExit(f"usage: python -m benchmark.perf.networks [cpu|paper|all] [threads]; sizes: {list(SIZES)}")
    rows = benchmark_networks(sizes, threads=threads)
    print(format_table(rows))
    return rows


if __name__ == "__main__":
    main()
