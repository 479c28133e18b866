# Root config of `bench train`: train one network method on one dataset for one or more seeds,
# keep the best validation checkpoint, predict labeled frames (train/val/test) and videos as
# Lightning Pose CSVs per view. `bench train method=mvt_pp profile=cpu seeds=[0,1,2]`.
defaults:
  - _self_          # first: the profile may set data_root etc.; the command line still wins
  - dataset: synth-fly
  - method: mvt
  - backbone: vit_small_patch16_224_dino
  - profile: cpu

data_root: datasets          # where datasets live (synthetic ones are generated here when missing)
results_dir: results         # runs go to <results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/seed<seed>[-pseudo-<digest>]
shared_data: ${repo_root:}/../shared/data
seed: 0                      # seeds the split (train/val) and the model
seeds: null                  # a list trains an ensemble, one member per seed (overrides `seed`)
n_train: 200                 # labeled training frames (int or "all"); clipped to what the split has when `n_train_clip`
n_train_clip: true
run_dir: null                # explicit output folder (one seed only); null = the layout above
# Cropped datasets (labeled crops, full-frame videos; paper Appendix A.3): videos are predicted top-down.
# A coarse detector (trained once per dataset and config, cached under
# <results_dir>/networks/<dataset>/detector/<hash>/) finds the animal in each full frame; the box around its
# confident keypoints uses the crops' rule (side at least the labeled crops' scale: `side`), the pose network predicts the crop, predictions go back to
# full-frame pixels. Its training frames: synthetic presets render them into <dataset root>/detector-frames;
# real data names them with the dataset config's `detector_data: <folder>`.
detector:
  method: svt                  # a registered method (benchmark/conf/method), trained on all keypoints
  image_size: null             # (H, W) of the detector input; null = the frame size under train.max_view_pixels
  iterations: null             # null = train.iterations
  seed: 0                      # seeds the detector's train/val split (all training rows) and its init
  min_confidence: 0.1          # keypoints below this confidence do not shape the box
  min_keypoints: 3             # fewer confident keypoints: the frame carries the previous frame's box
  extent_quantiles: [0.0, 1.0] # box extent between these quantiles of the keypoints (0, 1: the crops' rule)
  margin: null                 # null = the dataset's crop rule (synthetic.crop.margin), else 0.2
  min_size: null               # null = the dataset's crop rule (synthetic.crop.min_size), else 12 px
  # side: keypoints = the crops' rule alone; labeled = the box side per view is also at least side_scale x
  # the side_quantile of that view's labeled crop sides (ds.bboxes), so a detector whose keypoints clump
  # still cuts at (about) the crops' scale. synth-chickadee, profile=cpu (detector 300 steps): video error
  # 12.8 px with `keypoints`/extent, 10.4 px with labeled x2 + median center (box coverage 0.5% -> 71%).
  side: labeled
  side_quantile: 0.5
  side_scale: 2.0
  center: median               # box center: extent = middle of the keypoints' extent (crops' rule), median = median keypoint
  smooth_window: 5             # running median of box centers and sides over this many frames
pseudo_labels:               # distillation: an extra Lightning Pose folder of pseudo-labeled frames added to train
  root: null                 # (benchmark.loaders.pseudo_labels); digest names its content in the run's config hash
  digest: null
