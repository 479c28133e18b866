# 3D augmentation (scale/translate the triangulated pose, reproject, warp each view) versus
# independent per-view geometric augmentation, both with the 3D loss. Calibrated datasets only.
name: aug3d
kind: networks
methods:
  - {name: mvt_3d, label: 3D augmentation}
  - {name: mvt_3d, label: per-view augmentation, overrides: [method.augment_3d=null, method.geometric_augment=true]}
n_train: null
