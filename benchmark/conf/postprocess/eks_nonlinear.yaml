# Nonlinear multi-view EKS (paper Appendix "Nonlinear EKS"): a 3D latent per keypoint observed through
# the calibrated cameras' projection (distortion included), extended Kalman smoother (dynamax); s per
# keypoint by s_rule unless smooth_param is given; optional variance inflation. Needs calibration (`rig`).
_target_: methods.postprocess.eks_nonlinear
_partial_: true
inflate: true             # variance inflation before smoothing (Appendix "Variance inflation")
threshold: 5.0            # squared-Mahalanobis inflation threshold
max_doublings: 20         # cap on variance doublings per entry
smooth_param: null        # null: s per keypoint by s_rule; else a float or a list (one per keypoint), world units² per frame
s_fit_frames: 10000       # s is fitted on the first this-many frames (null: all); smoothing uses all
s_rule: cv_min            # how s is chosen (methods/postprocess/s_rules.py): cv_min (default), paper (Adam on the NLL), constant_r, heldout, lomo
adam: {_target_: methods.postprocess.AdamConfig, lr: 0.25, max_iter: 300, tol: 1.0e-3}
