# Treadmill Mouse (Warren et al. 2021): 2 views (side + bottom through a mirror) split from one
# 396x406 camera frame, 7 keypoints, 250 Hz, uncalibrated. Real data: datasets/mouse/README.md.
name: mouse
version: 1                 # bump when the data or its split changes
kind: lightning_pose       # lightning_pose | mirror_fused | synthetic
animal: mouse               # the animal shown: `bench pretrain` leaves its synthetic preset out of the corpus (pretrain.leave_out_target)
root: ${data_root}/mouse
views: [top, bot]
keypoints: [paw1LH, paw2LF, paw3RF, paw4RH, tailBase, tailMid, nose]
calibrated: false
latent_dim: 3              # mvEKS latent dimension
fps: 250
image_size: [128, 256]     # (H, W) the networks resize views to (paper profile)
distill_keep_fraction: 0.7   # distillation N_f share of each video (paper Appendix)
split:
  val_fraction: 0.05
  test_fraction: 0.25      # only used when the layout has no CollectedData_<view>_new.csv
  n_train: [100, 200, 400, all]
