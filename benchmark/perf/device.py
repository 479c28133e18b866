"""Device part of `bench perf` (``benchmarks=[device_throughput] device=cuda|cpu``): MVT++ training
throughput at the paper's sizes with bf16 autocast, model-FLOPs utilisation and prediction frames per
second.

On CUDA it times MVT++ Lightning training steps (``bf16-mixed``) at 6 views x 256x256 and 2 views x
128x256 for ViT-S/16 and ViT-B/16 (random init: no weights can be fetched on the device machine). On the
CPU the same code path runs at a tiny size (2 views x 32x32, the smoke profile's 2-block ViT, float32),
so tests cover it.

Model FLOPs are counted by `torch.utils.flop_counter.FlopCounterMode` over one forward + backward of the
bare backbone at the MVT's token count (all views side by side): the network's matrix products, which
dominate a step; heads, augmentation and the 3D loss are left out, so the utilisation is a slight
underestimate. Utilisation = FLOPs / step time / the card's dense bf16 peak (`PEAK_BF16`, by device name;
none on a CPU, where achieved GFLOP/s are reported instead).
"""

from __future__ import annotations

from typing import Any

import torch

from benchmark.perf.networks import prediction_fps, profile_settings, synthetic_samples, train_step_time

__all__ = ["PEAK_BF16", "SIZES", "device_rows", "step_flops"]

# dense bf16 tensor-core peaks (FLOP/s), from the vendor's data sheets
PEAK_BF16 = {"H100": 989e12, "H200": 989e12, "A100": 312e12, "L40S": 362e12, "L4": 121e12}

BACKBONES = {
    "ViT-S/16": {"name": "vit_small_patch16_224.dino", "pretrained": False, "kwargs": {}},
    "ViT-B/16": {"name": "vit_base_patch16_224.dino", "pretrained": False, "kwargs": {}},
}
TINY = {
    "tiny ViT": {
        "name": "vit_small_patch16_224.dino",
        "pretrained": False,
        "kwargs": {"embed_dim": 64, "depth": 2, "num_heads": 2},
    }
}
SIZES = {
    "cuda": [(6, (256, 256), 30), (2, (128, 256), 7)],
    "cpu": [(2, (32, 32), 4)],
}


def step_flops(backbone: dict, views: int, hw: tuple[int, int], batch: int, device: str) -> float:
    """FLOPs of one forward + backward of the bare backbone on ``batch`` images of all views side by side."""
    # lazy: timm; torch.utils.flop_counter loads triton: only for the FLOP count
    import timm
    from torch.utils.flop_counter import FlopCounterMode

    h, w = hw
    model = timm.create_model(
        backbone["name"], pretrained=False, num_classes=0, img_size=(h, w * views), **(backbone.get("kwargs") or {})
    ).to(device)
    x = torch.rand(batch, 3, h, w * views, device=device)
    with FlopCounterMode(display=False) as counter:
        model.forward_features(x).float().mean().backward()
    return float(counter.get_total_flops())


def _peak(device: str) -> float | None:
    if device != "cuda":
        return None
    name = torch.cuda.get_device_name()
    return next((peak for key, peak in PEAK_BF16.items() if key in name), None)


def device_rows(device: str, batch: int = 8, steps: int = 10, warmup: int = 3) -> list[dict[str, Any]]:
    """Rows ``{work, size, seconds_per_step, fps, flops, mfu, note}`` for MVT++ training on `device`."""
    if device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("bench perf device=cuda: no CUDA device is visible (device=cpu times the tiny sizes)")
    _, train = profile_settings("paper" if device == "cuda" else "smoke")
    backbones = BACKBONES if device == "cuda" else TINY
    precision = "bf16-mixed" if device == "cuda" else "32-true"
    peak = _peak(device)
    rows = []
    for views, hw, keypoints in SIZES[device]:
        samples, rig = synthetic_samples(max(2 * batch, 16), views, hw, keypoints)
        for label, backbone in backbones.items():
            seconds, module = train_step_time(
                "mvt_pp",
                backbone,
                train,
                samples,
                rig,
                hw,
                batch=batch,
                steps=steps,
                warmup=warmup,
                accelerator=device,
                precision=precision,
            )
            module.to(device)
            fps = prediction_fps(module, samples, batch)
            flops = step_flops(backbone, views, hw, batch, device)
            achieved = flops / seconds
            mfu = achieved / peak if peak else None
            rows.append(
                {
                    "work": f"MVT++ train step, {label}, {precision}",
                    "size": f"{views}v x {hw[0]}x{hw[1]}, batch {batch}",
                    "seconds_per_step": seconds,
                    "fps": fps,
                    "flops": flops,
                    "mfu": mfu,
                    "note": (
                        f"{achieved / 1e9:.0f} GFLOP/s"
                        + (f" = {mfu:.1%} of {torch.cuda.get_device_name()} bf16 peak (target >= 30%)" if mfu else "")
                        + f"; prediction {fps:.1f} frames/s; {flops / 1e9:.1f} GFLOP/step (backbone fwd+bwd)"
                    ),
                }
            )
    return rows
