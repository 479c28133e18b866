"""Hydra structured configs: the types and defaults of the root configs, registered in Hydra's ConfigStore.

``train.yaml``, ``run.yaml`` and ``smooth.yaml`` list their schema first in their defaults, so a composed
config is checked against these dataclasses: a misspelt key (``train.iteration=``) or a value of the wrong
type (``train.iterations=abc``) fails when the config is composed, naming the key. The config groups
(dataset, method, backbone, ablation, postprocess) keep their own YAML shapes (``Any`` here); the
sections every run shares are typed. ``train:`` is made from `methods.network_options.TrainOptions`, the one
definition of the training options (torch-free, so `bench smooth` never loads torch), plus how the harness
sizes the network input.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, List, Optional, Union

from methods.network_options import TrainOptions

__all__ = [
    "TrainSection",
    "DetectorSection",
    "PredictSection",
    "PseudoLabelsSection",
    "RunSection",
    "PretrainSection",
    "TrainRoot",
    "RunRoot",
    "SmoothRoot",
    "register_schemas",
    "train_options",
]


def _schema_type(tp: Any) -> Any:
    """A `TrainOptions` annotation as OmegaConf takes it: ``X | None`` as ``Optional``, unions as ``Union``,
    tuples as lists (YAML has lists)."""
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is Union:
        return Union[tuple(_schema_type(a) for a in typing.get_args(tp))]  # Union[X, None] is Optional[X]
    if typing.get_origin(tp) is tuple:
        return List[typing.get_args(tp)[0]]
    return tp


def _schema_field(name: str, tp: Any, default: Any) -> tuple[str, Any, Any]:
    if isinstance(default, tuple):
        return name, _schema_type(tp), field(default_factory=lambda: list(default))
    return name, _schema_type(tp), field(default=default)


def _train_section() -> type:
    """``train:``: every field of `methods.network_options.TrainOptions` with its default (the one definition;
    ``image_size`` null here: the harness sizes the input from the dataset) plus the harness's own keys."""
    hints = typing.get_type_hints(TrainOptions)
    own = [
        _schema_field(f.name, hints[f.name], f.default)
        for f in dataclasses.fields(TrainOptions)
        if f.name != "image_size"
    ]
    harness = [
        # (H, W); null: the dataset's size shrunk to max_view_pixels (`benchmark.network_run.shared.resolve_image_size`)
        ("image_size", Optional[List[int]], field(default=None)),
        ("max_view_pixels", Optional[int], field(default=None)),  # at most this many pixels per view (null: no limit)
        ("size_multiple", int, field(default=32)),  # sides rounded to a multiple (ViT patch, ResNet/heatmap stride)
        ("loss_3d_log_weight", float, field(default=0.3)),  # the 3D loss's log weight of mvt_3d and mvt_pp
        ("mvt_calibrated_augment", str, field(default="3d")),  # multi-view models on calibrated data: 3d | per_view
    ]
    section = dataclasses.make_dataclass("TrainSection", own + harness)
    section.__module__, section.__doc__ = __name__, _train_section.__doc__
    return section


TrainSection = _train_section()
HARNESS_TRAIN_KEYS = ("max_view_pixels", "size_multiple", "loss_3d_log_weight", "mvt_calibrated_augment")


def train_options(train: dict) -> TrainOptions:
    """The `methods.network_options.TrainOptions` of a (plain) ``train:`` section (harness-only keys left out)."""
    return TrainOptions.from_config({k: v for k, v in train.items() if k not in HARNESS_TRAIN_KEYS})


@dataclass
class DetectorSection:
    """``detector:``: the coarse detector of cropped datasets (paper Appendix A.3, `benchmark.network_run.topdown`)."""

    method: str = "svt"  # a registered method, trained on all keypoints
    image_size: Optional[List[int]] = None  # (H, W) detector input; null: the frame under max_view_pixels
    iterations: Optional[int] = None  # null: train.iterations
    seed: int = 0  # seeds the detector's split and init
    min_confidence: float = 0.1  # keypoints below this do not shape the box
    min_keypoints: int = 3  # fewer: the frame carries the previous frame's box
    extent_quantiles: List[float] = field(default_factory=lambda: [0.0, 1.0])
    margin: Optional[float] = None  # null: the dataset's crop rule, else 0.2
    min_size: Optional[float] = None  # null: the dataset's crop rule, else 12 px
    # keypoints: the crops' rule alone; labeled: the side per view is also >= side_scale x the side_quantile
    # of that view's labeled crop sides. side_scale is chosen on validation: the validation rows' full frames,
    # scored through detector -> box -> crop network (`bench boxes`)
    side: str = "labeled"
    side_quantile: float = 0.5
    side_scale: float = 1.0
    center: str = "median"  # extent: middle of the keypoints' extent; median: median keypoint
    smooth_window: int = 5  # running median of box centres and sides over this many frames
    # calibrated datasets: the detector's keypoints made consistent across views before the boxes are built
    # (`methods.networks.topdown.rig_consistent_keypoints`): all = every view takes the projection of the
    # keypoint triangulated from its confident views, outliers = only the views more than rig_max_offset px
    # from it (and the unconfident ones), off = each view's own keypoints. all chosen on validation (bench
    # boxes, synth-chickadee, cpu, seed 0; README); ignored on uncalibrated datasets
    rig: str = "all"
    rig_max_offset: float = 4.0


@dataclass
class PredictSection:
    batch_size: int = 16
    videos: bool = True
    max_video_frames: Optional[int] = None


@dataclass
class PseudoLabelsSection:
    root: Optional[str] = None  # a Lightning Pose folder of pseudo-labeled frames added to train
    digest: Optional[str] = None  # its content digest (the folder's own record keys the run)


@dataclass
class RunSection:
    seeds: List[int] = field(default_factory=lambda: [0])
    n_train: Union[int, str] = 200


@dataclass
class PretrainSection:
    """``pretrain:``: how `bench pretrain` makes a backbone (`benchmark.network_run.pretrain`;
    `backbone.weights=bench-pretrain` loads it). Corpora: each dataset in ``datasets`` rendered at each of
    ``seeds`` (dataset seeds no benchmark split uses: other rigs, sessions and lighting), ``n_frames`` labeled
    instants each, every view."""

    objective: str = "supervised"  # supervised (multi-corpus heatmaps) | mae (masked autoencoding)
    datasets: List[str] = field(default_factory=lambda: ["synth-fly", "synth-mouse", "synth-chickadee"])
    seeds: List[int] = field(default_factory=lambda: [1000])
    # drop the datasets of the run's own animal from the corpus (the leave_target_out arm;
    # benchmark.network_run.pretrain)
    leave_out_target: bool = False
    n_frames: int = 1000
    iterations: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.05
    mask_ratio: float = 0.75
    # supervised: share of the steps on a multi-view corpus that encode an instant's views jointly, as the MVT
    # does. 0: single images, as the paper's ImageNet backbones were pretrained
    multiview_fraction: float = 0.0
    seed: int = 0
    cache_dir: str = "${results_dir}/pretrained"
    ship: bool = False  # `bench pretrain pretrain.ship=true`: copy the result into the package (benchmark/pretrained/)


@dataclass
class _Common:
    data_root: str = "datasets"
    data_variant: str = ""  # a sub-folder of data_root for synthetic datasets ("smoke/" under profile=smoke)
    results_dir: str = "results"
    sample_data: str = "${repo_root:}/benchmark/sample_data"


@dataclass
class _RunCommon(_Common):
    dataset: Any = None
    backbone: Any = None
    profile_name: Optional[str] = None
    train: TrainSection = field(default_factory=TrainSection)
    detector: DetectorSection = field(default_factory=DetectorSection)
    predict: PredictSection = field(default_factory=PredictSection)
    run: RunSection = field(default_factory=RunSection)
    pretrain: PretrainSection = field(default_factory=PretrainSection)


@dataclass
class TrainRoot(_RunCommon):
    """``train.yaml`` (`bench train`, and every network run an ablation composes)."""

    method: Any = None
    seed: int = 0
    seeds: Optional[List[int]] = None
    n_train: Union[int, str] = 200
    run_dir: Optional[str] = None
    pseudo_labels: PseudoLabelsSection = field(default_factory=PseudoLabelsSection)


@dataclass
class RunRoot(_RunCommon):
    """``run.yaml`` (`bench run ablation=<name>`)."""

    ablation: Any = None
    reuse: str = "code"  # code: reuse finished runs of the same config and code; any: whatever code made them
    seeds: Optional[List[int]] = None
    n_train: Optional[Any] = None
    jax_cache_dir: Optional[str] = "~/.cache/mvpose-bench/jax"  # the smoothers' compiled programs (null: off)


@dataclass
class SmoothRoot(_Common):
    """``smooth.yaml`` (`bench smooth`)."""

    input_dir: str = "???"
    views: List[str] = field(default_factory=lambda: ["???"])
    out_dir: str = "???"
    calibration: Optional[str] = None
    heldout_dir: Optional[str] = None  # members' predictions on labelled frames none trained on: variance calibration
    heldout_labels: Optional[str] = None  # those frames' labels: CollectedData_<view>.csv per view
    jax_cache_dir: Optional[str] = "~/.cache/mvpose-bench/jax"
    # a prediction coordinate beyond the bound (10 x the image's longer side with a calibration, else max_abs_px)
    # is refused naming its file, row, keypoint and column; on_outlier=nan: treated as missing and named
    on_outlier: str = "refuse"
    max_abs_px: float = 1.0e6
    allow_duplicate_frames: bool = False  # a frame named twice in a member's CSV: refused unless true
    allow_degenerate_rig: bool = False  # a calibration failing a rig check (methods.geometry.rig_checks): warn
    individual: Optional[str] = None  # SLEAP / DeepLabCut members: the track (individual) to smooth, by name
    slp_out: bool = False  # SLEAP .slp members: also write the smoothed points back as <out_dir>/smoothed.slp
    postprocess: Any = None


SCHEMAS = {"train_schema": TrainRoot, "run_schema": RunRoot, "smooth_schema": SmoothRoot}


def register_schemas() -> None:
    """Store the root schemas in Hydra's ConfigStore (idempotent)."""
    # lazy: Hydra, only where the CLI registers the schemas; reading the sections needs neither Hydra nor OmegaConf
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    for name, node in SCHEMAS.items():
        store.store(name=name, node=node)
