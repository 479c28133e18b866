# Real Treadmill Mouse frames (Warren et al. 2021; Lightning Pose example data, MIT): one camera
# and a mirror, both views fused in each 396x406 frame. The loader cuts each frame at row
# split_y into a top (side) view and a bot (bottom, through the mirror) view and shifts the labels
# into each view's pixels. 90 labeled frames, no calibration, no _new test file.
name: mirror-mouse-example
version: 1                 # bump when the data or its split changes
kind: mirror_fused
animal: mouse               # the animal shown: `bench pretrain` leaves its synthetic preset out of the corpus (pretrain.leave_out_target)
root: ${sample_data}/mirror-mouse-example   # shipped with the package: benchmark/sample_data/
views: [top, bot]
keypoints: [paw1LH, paw2LF, paw3RF, paw4RH, tailBase, tailMid, nose]   # shared by both views; obs* dropped
calibrated: false
latent_dim: 3
fps: 250
image_size: [128, 256]     # (H, W) per view, as the paper's Treadmill Mouse
mirror:
  csv: CollectedData.csv
  split_y: 168             # mirror line: rows < 168 are the top view, rows >= 168 the bot view
  views: ${..views}
  suffixes: [_top, _bot]   # keypoint name suffix of each view in the fused CSV
  drop_prefix: obs         # obstacle markers (obs_top, obsHigh_bot, obsLow_bot) are not body parts
split:
  val_fraction: 0.05
  test_fraction: 0.25
  n_train: [50, all]
