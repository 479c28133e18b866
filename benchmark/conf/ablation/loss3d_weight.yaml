# Sweep of the 3D loss's log weight (paper default 0.3, i.e. weight e^0.3), beside MVT without it (the same model and
# augmentation: the 3D loss is the only difference). Calibrated datasets only. Choose the weight on validation.
# The sweep uses the suite's loss (`loss_3d: suite`: normalised by the squared pose extent, capped per pair);
# "paper's 3D loss, e^0.3" is the paper's plain pairwise MSE at its weight, drawn as a reference line beside it.
name: loss3d_weight
kind: networks
methods:
  - {name: mvt_3d, label: "log w = -2", overrides: [method.loss_3d_log_weight=-2.0]}
  - {name: mvt_3d, label: "log w = -1", overrides: [method.loss_3d_log_weight=-1.0]}
  - {name: mvt_3d, label: "log w = 0.3", overrides: [method.loss_3d_log_weight=0.3]}
  - {name: mvt_3d, label: "log w = 1", overrides: [method.loss_3d_log_weight=1.0]}
  - {name: mvt_3d, label: "log w = 2", overrides: [method.loss_3d_log_weight=2.0]}
  - {name: mvt_3d, label: "paper's 3D loss, e^0.3", overrides: [method.loss_3d=paper, method.loss_3d_log_weight=0.3]}
  - {name: mvt, label: "no 3D loss (MVT)"}
n_train: null
# paired test-error differences by seed: each weight against MVT without the 3D loss, and the paper's loss
# against the suite's at the same weight
claims:
  - ["log w = -2", "no 3D loss (MVT)"]
  - ["log w = -1", "no 3D loss (MVT)"]
  - ["log w = 0.3", "no 3D loss (MVT)"]
  - ["log w = 1", "no 3D loss (MVT)"]
  - ["log w = 2", "no 3D loss (MVT)"]
  - ["paper's 3D loss, e^0.3", "no 3D loss (MVT)"]
  - ["paper's 3D loss, e^0.3", "log w = 0.3"]
