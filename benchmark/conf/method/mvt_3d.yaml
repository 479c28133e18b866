# MVT + 3D augmentation + 3D loss (calibrated datasets only): 3D scale U(0.8, 1.2) about the median and
# translation up to 25% of the extent; pairwise-triangulation MSE to the triangulated labels, weight e^0.3.
_target_: methods.networks.mvt.make_method
name: mvt_3d
photometric_augment: true
augment_3d: {scale: [0.8, 1.2], translate: 0.25}
calibrated_augment: ${train.mvt_calibrated_augment}   # 3d (paper); per_view (profile=cpu): the per-view geometric augmentation instead, the 3D loss un-warping each view's points
loss_3d_log_weight: ${train.loss_3d_log_weight}   # the profile's: paper 0.3 (e^0.3); profile=cpu -2.0
loss_3d_cap: 0.05       # per camera pair, pose extents²: a pair above adds 0.05 and no gradient (null: no cap; it diverges at profile=cpu)
loss_3d: suite          # suite: the error in pose extents², capped per pair (this suite's additions); paper: the paper's plain MSE in calibration units, no normalisation, no cap
