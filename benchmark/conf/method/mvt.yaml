# Multi-view transformer: all views' patch tokens in one sequence (fixed position encoding per patch +
# a learnable view embedding per view), same head as svt; photometric augmentation, plus a geometric one
# on calibrated data (below).
_target_: methods.networks.mvt.make_method
name: mvt
photometric_augment: true
# calibrated data: the 3D augmentation of mvt_3d (paper Appendix C, multi-view models with calibration), or
# with `train.mvt_calibrated_augment=per_view` (profile=cpu, measured: README) the per-view geometric
# augmentation in its place; uncalibrated data: none (the paper's rule)
augment_3d: {scale: [0.8, 1.2], translate: 0.25}
augment_3d_if_calibrated: true
calibrated_augment: ${train.mvt_calibrated_augment}
