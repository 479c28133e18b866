# @package _global_
# profile=cpu: a laptop CPU. A small ViT (patch 8, width 128, depth 4: 0.8M parameters) pretrained by
# `bench pretrain` on rendered animals other than the run's own, views of at most 64x128 pixels (synth-fly:
# 6 views of 64x64), batch 8 instances. Schedules and curricula: the paper's recipe scaled to
# `train.iterations`. Why each number is what it is: docs/history/in_domain_2026-12.md, "The CPU profile's settings" (notes).
profile_name: cpu
train:
  # where MVT's validation curve on synth-fly flattens
  iterations: 1500
  # the 3D loss's log weight (mvt_3d, mvt_pp); the paper's is 0.3 (`train.loss_3d_log_weight=0.3`). Chosen on
  # validation: the largest weight within 5% of MVT without the loss
  loss_3d_log_weight: -2.0
  # multi-view models on calibrated data: the per-view geometric augmentation in place of the paper's 3D
  # augmentation (`train.mvt_calibrated_augment=3d`; the 3D loss un-warps each view's points), chosen on
  # validation at 1500 steps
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
  # map of a 64x96 synth-mouse view is 4x6 cells instead of 2x3 (chosen on validation)
  resnet_kwargs: {output_stride: 16}
# `bench pretrain` (benchmark/network_run/pretrain.py): the corpus and schedule of the CPU profile's own pretrained ViT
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
