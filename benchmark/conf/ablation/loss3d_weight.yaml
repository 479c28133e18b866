# Sweep of the 3D loss's log weight (paper default 0.3, i.e. weight e^0.3). Calibrated datasets only.
name: loss3d_weight
kind: networks
methods:
  - {name: mvt_3d, label: "log w = -2", overrides: [method.loss_3d_log_weight=-2.0]}
  - {name: mvt_3d, label: "log w = -1", overrides: [method.loss_3d_log_weight=-1.0]}
  - {name: mvt_3d, label: "log w = 0.3", overrides: [method.loss_3d_log_weight=0.3]}
  - {name: mvt_3d, label: "log w = 1", overrides: [method.loss_3d_log_weight=1.0]}
  - {name: mvt_3d, label: "log w = 2", overrides: [method.loss_3d_log_weight=2.0]}
n_train: null
