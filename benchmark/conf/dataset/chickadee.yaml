# Chickadee (Chettih et al. 2024): 6 cameras around a large arena, 18 keypoints, 60 Hz,
# calibrated with strong distortion; labeled frames are crops around the bird (bboxes_<view>.csv),
# resized to 320x320. Real data: datasets/chickadee/README.md.
name: chickadee
version: 1                 # bump when the data or its split changes
kind: lightning_pose       # lightning_pose | mirror_fused | synthetic
animal: chickadee               # the animal shown: `bench pretrain` leaves its synthetic preset out of the corpus (pretrain.leave_out_target)
root: ${data_root}/chickadee
views: null                # ordered view names; null = discover from CollectedData_<view>.csv (sorted)
keypoints: null            # null = all keypoints of the CSVs, in file order
calibrated: true           # calibration.toml or calibrations/<session>.toml must exist
latent_dim: 6              # mvEKS latent dimension (paper: 6 for the distorted chickadee rig)
fps: 60
image_size: [256, 256]     # (H, W) the networks resize views to (paper profile)
detector_data: null        # full frames of the labeled rows for the top-down video detector: a Lightning Pose
                           # layout with full-frame labels and the crop rows' frame ids (benchmark/network_run/topdown.py)
distill_keep_fraction: 0.667   # distillation N_f share of each video (paper Appendix)
split:
  val_fraction: 0.05
  test_fraction: 0.25      # only used when the layout has no CollectedData_<view>_new.csv
  n_train: [100, 200, 400, all]
