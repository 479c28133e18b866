"""Pose networks (paper Methods 3.1-3.3): timm backbones, SVT / MVT with a shared heatmap head,
patch and view masking, per-view and 3D augmentation, the 3D loss, Lightning training, prediction.

Torch-only (no JAX); never imports the harness. Typical use::

    spec = methods.networks.mvt.make_method("mvt_pp", patch_mask={...}, augment_3d={...}, loss_3d_log_weight=0.3)
    result = train_network(spec, backbone_cfg, TrainOptions(...), train_samples, val_samples, out_dir, seed=seed,
                           rigs_train=rig, rigs_val=rig)
    module = load_module(result.best_checkpoint)
    predictions = predict_samples(module, test_samples)          # xy (T, V, K, 2), confidence (T, V, K)
    # cropped datasets: detector on full frames -> boxes -> crop-trained network -> full-frame pixels
    predictions, boxes = predict_videos_topdown(detector, module, video_paths, box_margin=0.2, box_min_size=12)
"""

from methods.networks.backbones import Backbone, BackboneSpec, BackboneWeightsError, build_backbone
from methods.networks.method import Augment3DSpec, MethodSpec, PatchMaskSpec, ViewMaskSpec
from methods.networks.model import NetworkSpec, PoseNetwork
from methods.networks.module import PoseModule, Schedule
from methods.networks.predict import Predictions, predict_samples, predict_videos, stack_ensemble
from methods.networks.topdown import predict_videos_topdown
from methods.networks.training import CalibrationRequired, TrainOptions, TrainResult, load_module, train_network

__all__ = [
    "Augment3DSpec",
    "Backbone",
    "BackboneSpec",
    "BackboneWeightsError",
    "CalibrationRequired",
    "MethodSpec",
    "NetworkSpec",
    "PatchMaskSpec",
    "PoseModule",
    "PoseNetwork",
    "Predictions",
    "Schedule",
    "TrainOptions",
    "TrainResult",
    "ViewMaskSpec",
    "build_backbone",
    "load_module",
    "predict_samples",
    "predict_videos",
    "predict_videos_topdown",
    "stack_ensemble",
    "train_network",
]
