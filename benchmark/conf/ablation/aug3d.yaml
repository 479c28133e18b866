# 3D augmentation (scale/translate the triangulated pose, reproject, warp each view) versus
# independent per-view geometric augmentation, neither with the 3D loss, so the comparison isolates
# the augmentation (paper Appendix "3D augmentations"). Calibrated datasets only. The third arm is the
# label rule of the 3D augmentation (`Augment3DSpec.labels`): the reprojections of the augmented 3D pose (the
# paper's wording) against the default, each view's warp applied to its labels. The rule is chosen on the
# summary's validation table (lower mean over seeds), not on the test claims.
name: aug3d
kind: networks
methods:
  - {name: mvt_3d, label: 3D augmentation, overrides: [method.loss_3d_log_weight=null, method.calibrated_augment=3d]}
  - {name: mvt_3d, label: per-view augmentation,
     overrides: [method.loss_3d_log_weight=null, method.calibrated_augment=per_view]}
  - {name: mvt_3d, label: "3D augmentation, reprojected labels",
     overrides: [method.loss_3d_log_weight=null, method.calibrated_augment=3d, +method.augment_3d.labels=reprojected]}
n_train: null
claims:   # paired test-error differences by seed (claims.csv)
  - [3D augmentation, per-view augmentation]
  - ["3D augmentation, reprojected labels", 3D augmentation]
