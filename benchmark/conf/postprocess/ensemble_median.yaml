# Ensemble median per (frame, view, keypoint) with the ensemble variance as its uncertainty (Fig. 3f's
# baseline). No calibration, no smoothing.
_target_: methods.postprocess.ensemble_median
_partial_: true
