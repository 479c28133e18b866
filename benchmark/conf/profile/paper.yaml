# @package _global_
# profile=paper: the paper's recipe, for a GPU. Pretrained backbone at the dataset's image size,
# 5000 iterations, batch 8 instances, Adam 1e-3 halved at 2000/3000/4000, backbone frozen for 400,
# best validation checkpoint; mixed precision on CUDA.
profile_name: paper
train:
  iterations: 5000
  batch_size: 8
  val_every: 250
  image_size: null
  max_view_pixels: null
  size_multiple: 32
  head_channels: 256
  heatmap_stride: 4
  heatmap_sigma: 1.25
  lr: 1.0e-3
  accelerator: auto
  precision: auto
  num_workers: 4
  progress: true
backbone:
  pretrained: true
  kwargs: {}
detector:
  image_size: [256, 256]   # the paper's coarse detector: full frames downsampled to 256x256
predict:
  batch_size: 32
  videos: true
  max_video_frames: null
# `bench run`: three seeds per (method, dataset) and 200 labeled training frames, as in the paper.
run: {seeds: [0, 1, 2], n_train: 200}
