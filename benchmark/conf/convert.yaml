# `bench convert`: another tool's multi-camera session into the suite's layout (benchmark/convert/__init__.py).
#   bench convert input=<file|folder> out_dir=<dir> [format=auto|slp|sleap_h5|dlc|dannce|anipose] [views=[...]]
input: ???
out_dir: ???
format: auto          # auto (from the suffix and an .h5's keys) | slp | sleap_h5 | dlc | dannce | anipose
views: null           # cameras to take, in this order (null: all the input has; a DeepLabCut folder needs them)
individual: null      # the track / DeepLabCut individual to take (null: the only one)
calibration: null     # an Anipose calibration TOML replacing (SLEAP) or adding (DeepLabCut) the rig
keypoints: null       # names for DANNCE's keypoints (its file holds none: kp01, kp02, ...)
image_size: null      # [W, H] for DANNCE's cameras (its file holds none: twice the principal point)
overwrite: false      # true: replace a non-empty out_dir

data_root: datasets
results_dir: results
