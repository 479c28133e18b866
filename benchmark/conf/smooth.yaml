# `bench smooth`: post-process an ensemble's prediction CSVs (one file per member and view).
#   bench smooth input_dir=<dir> views=[top,bot] postprocess=eks_linear out_dir=<dir>
#                [calibration=<toml>] [postprocess.inflate=false] [postprocess.smooth_param=<float>]
#                [heldout_dir=<dir> heldout_labels=<dir>]
# The post-processor and its settings: the config group conf/postprocess/ (`bench list`).
defaults:
  - smooth_schema   # types (benchmark/core/schema.py)
  - postprocess: eks_linear
  - _self_

input_dir: ???
views: ???
out_dir: ???
calibration: null         # Anipose calibration TOML; required by eks_nonlinear and anipose
heldout_dir: null         # the members' CSVs (named as in input_dir) on labelled frames no member trained on:
heldout_labels: null      #   with their labels (CollectedData_<view>.csv), the posterior variance is scaled so
                          #   the 90% interval holds 90% of those entries (methods/postprocess/calibration.py)
jax_cache_dir: ~/.cache/mvpose-bench/jax   # compiled smoothers kept between runs (null: off)
on_outlier: refuse        # a coordinate beyond the bound: refuse (one line naming file, row, keypoint, column) or nan
max_abs_px: 1.0e6         # the bound without a calibration; with one, 10 x each camera's longer image side
allow_duplicate_frames: false # true: a frame index named twice is taken as consecutive instants, not refused
individual: null          # SLEAP / DeepLabCut members (.slp, .analysis.h5, DLC .h5 / multi-animal CSV): the track to smooth
slp_out: false            # .slp members: also write the smoothed points as <out_dir>/smoothed.slp (sleap-io)
allow_degenerate_rig: false   # true: a calibration failing a rig check (methods/geometry/rig_checks.py) is warned about, not refused

data_root: datasets
results_dir: results
sample_data: ${repo_root:}/benchmark/sample_data   # real sample data shipped with the package
