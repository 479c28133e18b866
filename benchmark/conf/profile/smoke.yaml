# @package _global_
# profile=smoke: seconds, for tests. A tiny ViT (2 blocks, width 64) built through timm's
# VisionTransformer with random init, 32x32 views, a few iterations. Schedules and curricula are the
# paper's 5000-iteration recipe scaled to `train.iterations`.
profile_name: smoke
train:
  iterations: 4
  batch_size: 2
  val_every: 2
  image_size: null          # null: the dataset's image_size, shrunk to at most max_view_pixels per view
  max_view_pixels: 1024
  size_multiple: 32         # network sizes are multiples of this (ViT patch, ResNet stride 32, heatmap stride 4)
  head_channels: 16
  heatmap_stride: 4
  heatmap_sigma: 1.25
  lr: 1.0e-3
  accelerator: cpu
  precision: auto
  num_workers: 0
  progress: false
backbone:
  pretrained: false
  kwargs: {embed_dim: 64, depth: 2, num_heads: 2}
  resnet_kwargs: {layers: [1, 1, 1, 1], channels: [16, 32, 64, 128]}   # a tiny ResNet for the resnet50 method
pretrain: {n_frames: 8, iterations: 4, batch_size: 4}   # `bench pretrain profile=smoke`: seconds
predict:
  batch_size: 8
  videos: true
  max_video_frames: 6
# `bench run`: one seed, a handful of frames; synthetic datasets shrunk and generated apart from the
# full-size ones (under the results folder), so a smoke run never replaces a real-size dataset.
run: {seeds: [0], n_train: 8}
data_root: ${results_dir}/smoke-data
data_variant: smoke/     # <data_root>/smoke/<name>: even with data_root= given, never a full-size dataset's folder
dataset:
  synthetic: {n_labeled_sessions: 2, n_test_sessions: 1, n_labeled: 24, n_test: 6, session_frames: 200,
              n_videos: 1, video_frames: 40, supersample: 1}
