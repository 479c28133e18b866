# 3D augmentation (scale/translate the triangulated pose, reproject, warp each view) versus
# independent per-view geometric augmentation, neither with the 3D loss, so the comparison isolates
# the augmentation (paper Appendix "3D augmentations"). Calibrated datasets only.
name: aug3d
kind: networks
methods:
  - {name: mvt_3d, label: 3D augmentation, overrides: [method.loss_3d_log_weight=null, method.calibrated_augment=3d]}
  - {name: mvt_3d, label: per-view augmentation,
     overrides: [method.loss_3d_log_weight=null, method.calibrated_augment=per_view]}
n_train: null
claims: [[3D augmentation, per-view augmentation]]   # paired test-error difference by seed (claims.csv)
