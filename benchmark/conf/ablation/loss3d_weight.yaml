# Sweep of the 3D loss's log weight (paper default 0.3, i.e. weight e^0.3), beside MVT without it (the same model and
# augmentation: the 3D loss is the only difference). Calibrated datasets only. Choose the weight on validation.
name: loss3d_weight
kind: networks
methods:
  - {name: mvt_3d, label: "log w = -2", overrides: [method.loss_3d_log_weight=-2.0]}
  - {name: mvt_3d, label: "log w = -1", overrides: [method.loss_3d_log_weight=-1.0]}
  - {name: mvt_3d, label: "log w = 0.3", overrides: [method.loss_3d_log_weight=0.3]}
  - {name: mvt_3d, label: "log w = 1", overrides: [method.loss_3d_log_weight=1.0]}
  - {name: mvt_3d, label: "log w = 2", overrides: [method.loss_3d_log_weight=2.0]}
  - {name: mvt, label: "no 3D loss (MVT)"}
n_train: null
# paired test-error differences by seed: each weight against MVT without the 3D loss
claims:
  - ["log w = -2", "no 3D loss (MVT)"]
  - ["log w = -1", "no 3D loss (MVT)"]
  - ["log w = 0.3", "no 3D loss (MVT)"]
  - ["log w = 1", "no 3D loss (MVT)"]
  - ["log w = 2", "no 3D loss (MVT)"]
