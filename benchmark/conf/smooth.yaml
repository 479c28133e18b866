# `bench smooth`: post-process an ensemble's prediction CSVs (one file per member and view).
#   bench smooth input_dir=<dir> views=[top,bot] method=eks_linear inflate=true out_dir=<dir>
#                [calibration=<toml>] [smooth_param=<float>]
input_dir: ???
views: ???
out_dir: ???
method: eks_linear        # ensemble_median | eks_linear | eks_nonlinear | anipose
inflate: true             # variance inflation before smoothing (EKS methods only)
calibration: null         # Anipose calibration TOML; required by eks_nonlinear and anipose
smooth_param: null        # null: s per keypoint by Adam; else a float or a list (one per keypoint):
                          # latent step variance per frame, px² (eks_linear) or world units² (eks_nonlinear)
n_latent: 3               # linear EKS latent dimension d, 1 <= d < 2V (6 for chickadee-like data)
pca_quantile: 0.5         # fraction of complete frames, lowest ensemble variance first, used for PCA
threshold: 5.0            # squared-Mahalanobis inflation threshold
max_doublings: 20         # cap on variance doublings per entry
s_fit_frames: 10000       # s is fitted on the first this-many frames (null: all); smoothing uses all
adam: {lr: 0.25, max_iter: 300, tol: 1.0e-3}
jax_cache_dir: ~/.cache/mvpose-bench/jax   # compiled smoothers kept between runs (null: off)

data_root: datasets
results_dir: results
shared_data: ${repo_root:}/../shared/data
