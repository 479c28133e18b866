# Linear multi-view EKS (paper Appendix "Linear EKS"): a PCA latent of dimension n_latent shared by all
# views, random-walk dynamics with step variance s per keypoint (chosen by s_rule unless smooth_param is
# given), per-frame observation noise = the ensemble variance; optional variance inflation.
_target_: methods.postprocess.eks_linear
_partial_: true
inflate: true             # variance inflation before smoothing (Appendix "Variance inflation")
threshold: 5.0            # squared-Mahalanobis inflation threshold
max_doublings: 20         # cap on variance doublings per entry
smooth_param: null        # null: s per keypoint by s_rule; else a float or a list (one per keypoint), px² per frame
s_fit_frames: 10000       # s is fitted on the first this-many frames (null: all); smoothing uses all
s_rule: cv_min            # how s is chosen (methods/postprocess/s_rules.py): cv_min (default), paper (Adam on the NLL), constant_r, heldout, lomo
adam: {_target_: methods.postprocess.AdamConfig, lr: 0.25, max_iter: 300, tol: 1.0e-3}
n_latent: 3               # latent dimension d, 1 <= d < 2V (6 for chickadee-like data)
model_misfit: true        # add the PCA model's misfit to the predictive variance (false: the paper's diag(W P W^T) + D_t)
pca_quantile: 0.5         # fraction of complete frames, lowest ensemble variance first, used for PCA
