# MVT + patch masking: no masking before iteration 700, then 10% -> 50% of the patches of every view,
# linearly by iteration 5000 (iterations of the paper's 5000-iteration recipe; scaled to the profile);
# 3D augmentation on calibrated data, as mvt.
_target_: methods.networks.mvt.make_method
name: mvt_patchmask
photometric_augment: true
# calibrated data: the 3D augmentation of mvt_3d (paper Appendix C, multi-view models with calibration), or
# with `train.mvt_calibrated_augment=per_view` (profile=cpu, measured: README) the per-view geometric
# augmentation in its place; uncalibrated data: none (the paper's rule)
augment_3d: {scale: [0.8, 1.2], translate: 0.25}
augment_3d_if_calibrated: true
calibrated_augment: ${train.mvt_calibrated_augment}
patch_mask: {start: 700, end: 5000, ratio: [0.1, 0.5], patch: null}   # patch null = the backbone's patch size
