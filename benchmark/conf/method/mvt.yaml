# Multi-view transformer: all views' patch tokens in one sequence (fixed position encoding per patch +
# a learnable view embedding per view), same head as svt; photometric augmentation, plus 3D augmentation
# on calibrated data.
_target_: methods.networks.mvt.make_method
name: mvt
photometric_augment: true
# calibrated data: the 3D augmentation of mvt_3d (paper Appendix C, multi-view models with calibration);
# uncalibrated data: none (per-view geometric augmentation would break the views' shared geometry)
augment_3d: {scale: [0.8, 1.2], translate: 0.25}
augment_3d_if_calibrated: true
