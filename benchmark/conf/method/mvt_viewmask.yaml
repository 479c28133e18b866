# MVT + view masking: one random view masked from iteration 800, two from 2900 (when V > 2); the augmentation
# rule of every multi-view model (as mvt): on calibrated data the 3D augmentation, or the per-view geometric
# one with `train.mvt_calibrated_augment=per_view` (profile=cpu); on uncalibrated data none (the paper's rule).
# (Until issue 33 it had no geometric augmentation on calibrated data, unlike mvt and patch masking.)
_target_: methods.networks.mvt.make_method
name: mvt_viewmask
photometric_augment: true
augment_3d: {scale: [0.8, 1.2], translate: 0.25}
augment_3d_if_calibrated: true
calibrated_augment: ${train.mvt_calibrated_augment}
view_mask: {one_from: 800, two_from: 2900}
