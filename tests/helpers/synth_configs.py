"""Tiny variants of the synth-* dataset configs (the real yaml files, shrunk) for fast tests."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parents[2] / "benchmark" / "conf" / "dataset"
PRESET_NAMES = ("synth-mouse", "synth-fly", "synth-chickadee")


def load_config(name: str, tiny: bool = True, **synthetic):
    """The dataset config ``name`` (``data_root`` set so ``root`` resolves), shrunk when ``tiny``."""
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    cfg = OmegaConf.merge({"data_root": "/nonexistent"}, {"dataset": cfg}).dataset
    if tiny:
        small = {
            "n_labeled_sessions": 2,
            "n_test_sessions": 1,
            "n_labeled": 8,
            "n_test": 4,
            "session_frames": 120,
            "n_videos": 1,
            "video_frames": 6,
            "supersample": 1,
        }
        cfg.image_size = [32, 32] if name != "synth-mouse" else [24, 48]
        if "frame_size" in cfg.synthetic:
            small["frame_size"] = [40, 80]
        cfg.synthetic = OmegaConf.merge(cfg.synthetic, small)
    cfg.synthetic = OmegaConf.merge(cfg.synthetic, synthetic)
    return cfg
