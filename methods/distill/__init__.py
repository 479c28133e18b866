"""EKS distillation (Methods 3.5, Appendix "Ensembling and distillation"): pick pseudo-labeled video
frames by post-processor uncertainty (sigma2_max filter) and pose diversity (k-means on 3D poses),
and the geometric-consistency step applied to the distilled model. Arrays in, arrays out: extracting
the frames and retraining are the harness's (`benchmark.ablations.distillation`)."""

from methods.distill.pseudo_labels import PseudoLabels, geometric_consistency, pseudo_labels, video_poses
from methods.distill.selection import (
    Selection,
    default_n_keep,
    frame_uncertainty,
    kmeans_representatives,
    lowest_uncertainty,
    pca_latent,
    pose_features,
    random_frames,
    select_frames,
)

__all__ = [
    "PseudoLabels",
    "Selection",
    "default_n_keep",
    "frame_uncertainty",
    "geometric_consistency",
    "kmeans_representatives",
    "lowest_uncertainty",
    "pca_latent",
    "pose_features",
    "pseudo_labels",
    "random_frames",
    "select_frames",
    "video_poses",
]
