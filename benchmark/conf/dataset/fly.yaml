# Fly-Anipose (Karashchuk et al. 2021): 6 cameras around a head-fixed fly on a ball, 30 keypoints
# (5 joints x 6 legs), 300 Hz, calibrated. Real data: datasets/fly/README.md.
name: fly
version: 1                 # bump when the data or its split changes
kind: lightning_pose       # lightning_pose | mirror_fused | synthetic
animal: fly               # the animal shown: `bench pretrain` leaves its synthetic preset out of the corpus (pretrain.leave_out_target)
root: ${data_root}/fly
views: null                # ordered view names; null = discover from CollectedData_<view>.csv (sorted)
keypoints: null            # null = all keypoints of the CSVs, in file order
calibrated: true           # calibration.toml or calibrations/<session>.toml must exist
latent_dim: 3              # mvEKS latent dimension
fps: 300
image_size: [256, 256]     # (H, W) the networks resize views to (paper profile)
distill_keep_fraction: 0.75   # distillation N_f share of each video (paper Appendix)
split:
  val_fraction: 0.05
  test_fraction: 0.25      # only used when the layout has no CollectedData_<view>_new.csv
  n_train: [100, 200, 400, all]
