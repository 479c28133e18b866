"""Synthetic dataset configs: parsing, validation, and the registry of versioned animal presets.

A dataset config (``benchmark/conf/dataset/synth-*.yaml``) names a preset and its version under
``synthetic:``; everything else (image size, counts of cameras, keypoints, frames and videos, distortion,
noise, lighting) is a config value, so a new variant is a new yaml file. A preset's version changes when
its code would produce different data for the same config and seed: old versions stay
registered or fail loudly, never silently change.
"""

from __future__ import annotations

import dataclasses
import importlib
import zlib
from collections.abc import Mapping
from types import ModuleType
from typing import Any, List, Optional

import numpy as np
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from benchmark.loaders.dataset_config import DatasetConfigError, DatasetSection, dataset_section
from benchmark.loaders.errors import DatasetError

__all__ = ["SynthConfigError", "SynthConfig", "PRESETS", "preset_module", "parse_config", "keypoint_names", "rng_for"]

# (preset, version) -> module in benchmark.synthetic.animals; imported lazily.
PRESETS: dict[tuple[str, int], str] = {
    ("mouse", 1): "benchmark.synthetic.animals.mouse",
    ("mouse", 2): "benchmark.synthetic.animals.mouse_v2",
    ("fly", 1): "benchmark.synthetic.animals.fly",
    ("fly", 2): "benchmark.synthetic.animals.fly_v2",
    ("chickadee", 1): "benchmark.synthetic.animals.chickadee",
    ("creature", 1): "benchmark.synthetic.animals.creature",  # the generic pretraining corpus (never benchmarked)
}


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Everything the renderer reads from a dataset config (see the synth-*.yaml files for meanings)."""

    name: str
    version: int
    preset: str
    preset_version: int
    views: tuple[str, ...]
    keypoints: tuple[str, ...] | None
    fps: float
    image_size: tuple[int, int]  # (H, W) of labeled images (the crops for a cropped preset)
    frame_size: tuple[int, int]  # (H, W) of full camera frames (videos); = image_size unless cropped
    calibrated: bool
    cropped: bool
    # the ``synthetic:`` section; these defaults are the only ones (parse_config reads them from here)
    n_labeled_sessions: int = 4
    n_test_sessions: int = 1
    n_labeled: int = 100
    n_test: int = 20
    session_frames: int = 1000
    n_videos: int = 1
    video_frames: int = 300
    supersample: int = 2
    distortion: dict = dataclasses.field(default_factory=dict)
    noise_std: float = 0.02
    lighting: dict = dataclasses.field(default_factory=dict)
    background: dict = dataclasses.field(default_factory=dict)
    crop: dict = dataclasses.field(default_factory=dict)
    rig: dict = dataclasses.field(default_factory=dict)
    motion: dict = dataclasses.field(default_factory=dict)

    @property
    def n_views(self) -> int:
        return len(self.views)


# the keys of ``synthetic:`` that are not `SynthConfig` fields of the same name: (type, default)
_SECTION_ONLY = {
    "preset": (str, ""),
    "preset_version": (int, 1),
    "seed": (int, 0),  # the generation seed (`benchmark.network_run.shared.synthetic_seed`)
    "n_cameras": (Optional[int], None),  # None: as many as ``views``
    "frame_size": (Optional[List[int]], None),  # (H, W) of the full frames of a cropped preset
}


def _section_schema() -> type:
    """The ``synthetic:`` section's schema: its own keys and every `SynthConfig` field after ``cropped``, with
    that field's default (the defaults live in `SynthConfig` alone). OmegaConf checks a section against it, so
    a misspelt key or a value of the wrong type is refused naming the key; the mapping settings (distortion,
    lighting, ...) are checked by the code that reads them."""
    fields = [(k, tp, dataclasses.field(default=d)) for k, (tp, d) in _SECTION_ONLY.items()]
    names = [f.name for f in dataclasses.fields(SynthConfig)]
    for f in dataclasses.fields(SynthConfig)[names.index("cropped") + 1 :]:
        if f.default_factory is not dataclasses.MISSING:  # a mapping of settings
            fields.append((f.name, Optional[Any], dataclasses.field(default=None)))
        else:
            fields.append((f.name, {"int": int, "float": float}[str(f.type)], dataclasses.field(default=f.default)))
    section = dataclasses.make_dataclass("SyntheticSection", fields)
    section.__module__, section.__doc__ = __name__, _section_schema.__doc__
    return section


SyntheticSection = _section_schema()


def _checked_section(name: str, synth: Mapping) -> dict[str, Any]:
    """``synth`` checked against `SyntheticSection`, as a plain dict of the keys it sets (unset ones left out, so
    `SynthConfig`'s defaults apply)."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(SyntheticSection), OmegaConf.create(dict(synth)))
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", None) or "?"
        reason = str(err).splitlines()[0]
        raise SynthConfigError(f"dataset {name!r}: synthetic.{key}: {reason}") from None
    given = set(synth)
    return {k: v for k, v in OmegaConf.to_container(merged).items() if k in given}


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(SynthConfig) if f.default is not dataclasses.MISSING}


def _positive_int(section: Mapping, key: str, name: str, minimum: int = 1, default: Any = None) -> int:
    value = section.get(key, _DEFAULTS.get(key) if default is None else default)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise SynthConfigError(f"dataset {name!r}: synthetic.{key} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _size(value: Any, key: str, name: str) -> tuple[int, int]:
    if value is None or len(value) != 2 or any(int(v) < 8 for v in value):
        raise SynthConfigError(f"dataset {name!r}: {key} must be [height, width] with both >= 8, got {value!r}")
    return int(value[0]), int(value[1])


class SynthConfigError(DatasetError, ValueError):
    """A synthetic dataset config that cannot be rendered (the message names the dataset and the key)."""


def parse_config(cfg: Any) -> SynthConfig:
    """Read and check a synthetic dataset config (a mapping or DictConfig): its keys through the dataset schema
    (`benchmark.loaders.dataset_config.DatasetSection`), its ``synthetic:`` section through `SyntheticSection`.

    Raises:
        SynthConfigError: naming the dataset and the bad key (a key of neither schema, a value of the wrong
            type, unknown preset or version, view count that does not match ``n_cameras``, sizes, counts).
    """
    try:
        return _parse_config(dataset_section(cfg))
    except SynthConfigError:
        raise
    except DatasetConfigError as err:
        raise SynthConfigError(str(err)) from None
    except (TypeError, ValueError) as err:
        name = cfg.get("name", "?") if isinstance(cfg, Mapping) or hasattr(cfg, "get") else "?"
        raise SynthConfigError(
            f"dataset {name!r}: a synthetic setting is not a number of the right kind ({err})"
        ) from None


def _required(section: DatasetSection, key: str) -> Any:
    value = getattr(section, key)
    if value is None:
        raise SynthConfigError(f"dataset {section.name!r}: {key}: a synthetic dataset config needs it")
    return value


def _parse_config(section: DatasetSection) -> SynthConfig:
    """The `SynthConfig` of a checked dataset section.

    Raises:
        ValueError: naming the dataset and the bad key (unknown preset or version, view count that does not
            match ``n_cameras``, sizes, counts).
    """
    name, synth = section.name, section.synthetic
    if not isinstance(synth, Mapping):
        raise SynthConfigError(f"dataset {name!r}: no 'synthetic:' section, so it is not a synthetic dataset config")
    synth = _checked_section(name, synth)
    preset = str(synth.get("preset", ""))
    preset_version = _positive_int(synth, "preset_version", name, default=1)
    if (preset, preset_version) not in PRESETS:
        known = sorted(f"{p} v{v}" for p, v in PRESETS)
        raise SynthConfigError(
            f"dataset {name!r}: unknown synthetic preset {preset!r} version {preset_version}; known: {known}"
        )
    views = tuple(_required(section, "views"))
    n_cameras = _positive_int(synth, "n_cameras", name, default=len(views))
    if len(views) != n_cameras or len(set(views)) != len(views):
        raise SynthConfigError(
            f"dataset {name!r}: views {list(views)} must be {n_cameras} distinct names (synthetic.n_cameras)"
        )
    keypoints = section.keypoints
    image_size = _size(_required(section, "image_size"), "image_size", name)
    cropped = bool(synth.get("crop"))
    frame_size = _size(synth["frame_size"], "synthetic.frame_size", name) if cropped else image_size
    noise = float(synth.get("noise_std", _DEFAULTS["noise_std"]))
    if not 0.0 <= noise < 0.5:
        raise SynthConfigError(f"dataset {name!r}: synthetic.noise_std must be in [0, 0.5), got {noise}")
    parsed = SynthConfig(
        name=name,
        version=1 if section.version is None else section.version,
        preset=preset,
        preset_version=preset_version,
        views=views,
        keypoints=None if keypoints is None else tuple(str(k) for k in keypoints),
        fps=_required(section, "fps"),  # positive (the dataset schema)
        image_size=image_size,
        frame_size=frame_size,
        calibrated=True if section.calibrated is None else section.calibrated,
        cropped=cropped,
        n_labeled_sessions=_positive_int(synth, "n_labeled_sessions", name),
        n_test_sessions=_positive_int(synth, "n_test_sessions", name),
        n_labeled=_positive_int(synth, "n_labeled", name),
        n_test=_positive_int(synth, "n_test", name, minimum=0),
        session_frames=_positive_int(synth, "session_frames", name, minimum=2),
        n_videos=_positive_int(synth, "n_videos", name, minimum=0),
        video_frames=_positive_int(synth, "video_frames", name, minimum=2),
        supersample=_positive_int(synth, "supersample", name),
        distortion=dict(synth.get("distortion") or {}),
        noise_std=noise,
        lighting=dict(synth.get("lighting") or {}),
        background=dict(synth.get("background") or {}),
        crop=dict(synth.get("crop") or {}),
        rig=dict(synth.get("rig") or {}),
        motion=dict(synth.get("motion") or {}),
    )
    module = preset_module(parsed)
    if parsed.keypoints is not None:
        unknown = [k for k in parsed.keypoints if k not in module.KEYPOINTS]
        if unknown or len(set(parsed.keypoints)) != len(parsed.keypoints):
            raise SynthConfigError(
                f"dataset {name!r}: keypoints {unknown or list(parsed.keypoints)} are not distinct keypoints of "
                f"preset {preset!r} (it has {module.KEYPOINTS})"
            )
    per_session = parsed.n_labeled / parsed.n_labeled_sessions
    if per_session > parsed.session_frames // 2:
        raise SynthConfigError(
            f"dataset {name!r}: {parsed.n_labeled} labeled frames over {parsed.n_labeled_sessions} sessions need "
            f"synthetic.session_frames >= {int(2 * per_session)} (got {parsed.session_frames})"
        )
    return parsed


def preset_module(cfg: SynthConfig) -> ModuleType:
    """The animal module of a config's preset and version (its ``VERSION`` must be the registered one)."""
    module = importlib.import_module(PRESETS[(cfg.preset, cfg.preset_version)])
    if module.VERSION != cfg.preset_version:
        raise RuntimeError(f"{module.__name__} is version {module.VERSION}, registered as {cfg.preset_version}")
    return module


def keypoint_names(cfg: SynthConfig) -> list[str]:
    """The config's keypoints in order (all of the preset's when the config lists none)."""
    return list(cfg.keypoints) if cfg.keypoints is not None else list(preset_module(cfg).KEYPOINTS)


def rng_for(seed: int, cfg: SynthConfig, *keys: str | int) -> np.random.Generator:
    """An independent random stream for one part of a dataset (the rig, a session, a video's noise).

    Seeded by (seed, preset, preset version, keys) only, so e.g. the rig does not change when the number of
    sessions does, and every part is reproducible on any machine (crc32 of names, not Python's ``hash``).
    """
    words = [int(seed) & 0xFFFFFFFF, zlib.crc32(cfg.preset.encode()), cfg.preset_version]
    words += [zlib.crc32(str(k).encode()) for k in keys]
    return np.random.default_rng(np.random.SeedSequence(words))
