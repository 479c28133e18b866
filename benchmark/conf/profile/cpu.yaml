# @package _global_
# profile=cpu: a laptop CPU. A small ViT (patch 8, width 128, depth 4: 0.8M parameters) pretrained here by
# `bench pretrain` (about 9 min on 2 cores, once), views of at most 64x128 pixels (synth-fly: 6 views of
# 64x64), batch 8 instances. One MVT on synth-fly: 0.30-0.36 s a step on the 2-core reference machines, so
# 8-9.5 min for a `bench train` with its video predictions. Schedules and curricula: the paper's recipe scaled to `train.iterations`.
profile_name: cpu
train:
  # 1500 steps, from MVT's validation curve on v2 synth-fly (seed 0, pretrained here, paper-shaped halvings at
  # 0.4/0.6/0.8): 8.1 px at step 100, a mean-pose plateau near 6.5 px until ~600, then 3.9 px at 1000 and
  # 2.84 px at 1500 (flat within 10% of its fall from 1300). At 300 steps every network scores the mean pose.
  iterations: 1500
  # the 3D loss's log weight (mvt_3d, mvt_pp; the paper's 0.3 is `train.loss_3d_log_weight=0.3`), from MVT + 3D
  # loss's validation curve (seed 0): at 0.3 it learns slowly (5.05 px at step 1000, best 4.29; test 3.83 px,
  # 0.59x the mean pose, slopes 0.64-0.76), at -2.0 it follows MVT (3.41 px at 1000, best 2.55 against MVT's
  # 2.53; test 2.33 px, 0.36x, slopes 0.89-0.93). The 3D term's gradient outweighs the heatmap loss's, and
  # Adam's normalization lets the larger term set the step. Re-swept with the per-view augmentation
  # (`ablation=loss3d_weight`, seed 0, README): validation at 1500 rises with the weight (-2: 1.75, -1: 1.87,
  # 0.3: 2.20, 1: 3.61, 2: 5.52 px) and none beats MVT without the loss (1.69); -2 is the largest within 5% of it
  loss_3d_log_weight: -2.0
  # multi-view models on calibrated data: the per-view geometric augmentation in place of the paper's 3D
  # augmentation (`train.mvt_calibrated_augment=3d`; the 3D loss un-warps each view's points). MVT on v2
  # synth-fly, validation px at step 1500 by seed 0/1/2: per-view 1.76 / 1.79 / 1.47 against the 3D
  # augmentation's 2.53 / 2.32 / 2.17 (test 1.71 / 1.66 / 1.64 against 2.26 / 2.24 / 2.23); with it MVT leaves the
  # mean-pose plateau by step 300 (val 4.9 px) instead of ~600 (6.6-7.3 px at 300)
  mvt_calibrated_augment: per_view
  batch_size: 8
  val_every: 100
  image_size: null
  max_view_pixels: 8192
  size_multiple: 32
  head_channels: 64
  heatmap_stride: 4
  heatmap_sigma: 1.25
  lr: 1.0e-3
  accelerator: auto
  precision: auto
  num_workers: auto  # loader workers on the cores torch leaves free (2 cores, 2 threads: none); they augment on CPU
  progress: true
backbone:
  pretrained: true
  weights: bench-pretrain    # `bench pretrain`'s file for this backbone (built on first use); backbone.pretrained=false: random init
  kwargs: {embed_dim: 128, depth: 4, num_heads: 4, patch_size: 8}
  # the resnet50 method (random init here: `bench pretrain` builds ViTs only): timm's dilated last stage, so its
  # map of a 64x96 synth-mouse view is 4x6 cells instead of 2x3. Validation on synth-mouse, seed 0, 1500 steps:
  # best 1.26 px, flat from step 900, against stride 32's 2.43 px (flat from 1000; test 1.28 against 2.30 px,
  # top-view slope 0.91 against 0.79)
  resnet_kwargs: {output_stride: 16}
# `bench pretrain` (benchmark/pretrain.py): the corpus and schedule of the CPU profile's own pretrained ViT
pretrain:
  objective: supervised
  datasets: [synth-fly, synth-mouse, synth-chickadee]
  leave_out_target: true   # the corpus never holds the run's own animal (leave_target_out arm; issue 33)
  seeds: [1000]
  n_frames: 1000
  iterations: 2500
  batch_size: 32
predict:
  batch_size: 32
  videos: true
  max_video_frames: null
# `bench run`: seeds per (method, dataset) and labeled training frames (ablations may list their own).
run: {seeds: [0, 1], n_train: 200}
